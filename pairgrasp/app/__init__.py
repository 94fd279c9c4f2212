"""The application layer: the command line (cli.py), the resident HTTP service (service.py),
batches of frames (batch.py) and the local-process / Ray pool they run on (parallel.py)."""
