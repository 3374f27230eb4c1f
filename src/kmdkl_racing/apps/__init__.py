"""The applications: the headless race (`race`, `race_command`; the race itself is `session`'s), dataset generation
(`generate`), training (`train`, `models`), the experiment (`evaluate`, `experiment`, `scoring`,
`open_loop`, `open_loop_study`, `summary`, `stats`, `tables`, `report`, `results_section`), races in
parallel on local processes or a Dask cluster (`parallel`), bag extraction (`extract_bag`) and the ROS
demo (`demo`). The only layer that wires the simulator, the estimator, the predictors and the MPCC
together; the CLI dispatches here. May import every layer below it.
"""
