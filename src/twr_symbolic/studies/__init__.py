"""Studies over closed-loop runs: scenarios, metrics, robustness, estimation, margins, the demo.

``scenarios``   the paper's scenarios, region of attraction, equal-peak tuning
``metrics``     settling time, errors, voltages
``campaign``    many runs in blocks, on this process's threads or on Dask distributed
``robustness``  Monte Carlo over plant mismatch and sensors, both controllers
``uncertainty`` what is not known about the robot, as data: the robots a study draws
``tuning``      the gains that keep the most drawn robots upright (``tune``), checked on others
``estimation``  what estimating the state costs, estimator by estimator
``analysis``    the sampled loop's margins and frequency responses, controller by controller
``robots``      which robot a run's controllers and plant are, in every output
``figures``     the figure of a run
``demo``        ``make demo``: the table and the figures

Studies compose runtime runs; what they need of a design (gains, the linear model)
they read from the manifest, never by re-running the symbolic design.
"""
