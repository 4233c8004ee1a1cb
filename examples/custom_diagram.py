"""RoVer in your own Drake diagram: a station, a base policy, a verifier, and the RoVerSelector between them.

The verifier is `load_verifier`'s default (the shipped locator verifier, else the shipped PRM, else an untrained
one); any spec works, e.g. load_verifier("models/checkpoints/prm_small"), or an object of your own with
pre_encode(obs) and score(cache, actions) (`rover_drake.verifiers.Verifier`)."""

from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from rover_drake.policies import ScriptedNoisyPolicy
from rover_drake.station import build_station, get_plant, load_scenario
from rover_drake.systems import ObservationSystem, PolicySystem, PrivilegedObservation, PrmSystem, RoVerSelector
from rover_drake.systems.loop import connect_observation
from rover_drake.tasks import get_task
from rover_drake.tts import TtsConfig
from rover_drake.verifiers import load_verifier

task = get_task("pick_place")
scene = task.sample_scene(seed=0, condition="seen")
config = TtsConfig(num_proposals=8, num_expansions=24, mode="dg")  # N lives here; the PolicySystem draws it
b = DiagramBuilder()
station = b.AddSystem(build_station(task.add_to_scenario(load_scenario(), scene)))
observation = b.AddSystem(ObservationSystem(privileged=True))  # privileged: the scripted expert reads poses
policy = b.AddSystem(PolicySystem(ScriptedNoisyPolicy(task, pose_noise=0.3), num_proposals=config.num_proposals))
verifier, note = load_verifier(None, task=task.name)  # bound to the task where it is a locator verifier
prm = b.AddSystem(PrmSystem(verifier))
selector = b.AddSystem(RoVerSelector(config))
connect_observation(b, station, observation)  # cameras + right.state
b.Connect(observation.GetOutputPort("observation"), policy.GetInputPort("observation"))
b.Connect(observation.GetOutputPort("observation"), prm.GetInputPort("observation"))
b.Connect(station.GetOutputPort("right.state"), selector.GetInputPort("state"))
b.Connect(policy.GetOutputPort("proposals"), selector.GetInputPort("proposals"))
b.Connect(prm.GetOutputPort("prm"), selector.GetInputPort("prm"))
b.Connect(selector.GetOutputPort("action"), station.GetInputPort("right.action"))
privileged = b.AddSystem(PrivilegedObservation(task, get_plant(station)))
b.Connect(station.GetOutputPort("plant_state"), privileged.GetInputPort("plant_state"))
b.Connect(privileged.GetOutputPort("privileged"), observation.GetInputPort("privileged"))
diagram = b.Build()

simulator = Simulator(diagram)
context = simulator.get_mutable_context()
plant = get_plant(station)
task.set_initial_state(plant, plant.GetMyMutableContextFromRoot(context), scene)
privileged.set_scene(privileged.GetMyMutableContextFromRoot(context), scene)
observation.set_instruction(observation.GetMyMutableContextFromRoot(context), scene.instruction)
simulator.AdvanceTo(2.0)
diag = selector.GetOutputPort("diagnostics").Eval(selector.GetMyContextFromRoot(context))
print(f"verifier: {note}")
print(f"tick {diag.tick}: chose candidate {diag.chosen} of {len(diag.candidates)}, action {diag.action.round(3)}")
