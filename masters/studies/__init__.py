"""Studies of the method: the Sec. IV-B gain search (`experiment`), the paper's tuning check of a
parameter set (`design_check`, ``escmrac design``)."""
