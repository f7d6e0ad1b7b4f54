import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

from dcone.runtime import keep_freed_memory  # noqa: E402 - after the thread settings

keep_freed_memory()  # as the dcone command does
