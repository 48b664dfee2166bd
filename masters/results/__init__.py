"""What a run leaves behind: result files (`files`), the paper's metrics (`metrics`), figures
(`plots`) and the demonstration job (`demo`).

May import `..cosim`, `..structure`, `..errors` and `..monolithic`.
"""
