"""The science: integrators, metrics, the Rosenstein MLE, the Lyapunov spectrum and the
dynamics of a system, statistics, and scoring a reconstruction against the truth. Pure
computation over arrays and systems; it reads no files and runs no method."""
