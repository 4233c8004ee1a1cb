import os

# Two cores on CI: keep torch from oversubscribing them when Drake runs beside it.
os.environ.setdefault("OMP_NUM_THREADS", "2")
