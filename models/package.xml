<?xml version="1.0"?>
<package format="2">
  <name>rover_drake_models</name>
  <version>0.1.0</version>
  <description>Robot and scene models for rover-drake: a dual-arm cobot with parallel-jaw grippers, a table, a room, and the task objects.</description>
  <maintainer email="rover-drake@example.com">rover-drake</maintainer>
  <license>MIT</license>
</package>
