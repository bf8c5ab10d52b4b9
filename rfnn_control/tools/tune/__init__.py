"""``rfnn tune``: Optuna searches of every controller on the same budget, judged held out."""
