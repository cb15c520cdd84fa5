"""Trajectory jobs: planning a job (``planning``), submitting and reading it (``service``), the
executor back-ends (``executors``) and the runner that hands floors to them (``runner``)."""
