"""MLflow tracking: the run store, asynchronous run logging and run lookup.

Nothing here imports mlflow at module level; each function that needs it imports
it on first use, so the CLI stays fast to start.
"""
