"""What a run leaves behind: metrics, figures, the results folder and its report.

``metrics`` (RMSE, MAE, ITAE, overshoot, settling, the metrics table), ``plots`` (the
figures), ``results`` (CSV files and the results folder), ``report`` (``report.html``),
``animation`` (a run as GIF or MP4) and ``progress`` (bars on a terminal, lines
elsewhere). Nothing here runs a simulation.
"""
