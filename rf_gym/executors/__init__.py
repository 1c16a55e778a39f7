"""Evaluation: executors that run training jobs (inline, in worker processes, on Ray) and the
training cache in front of them."""
