"""Detectors scored against the labels: the errors and eq. (1) (``errors``), every detector on the
same scans (``compare``), and the table and figures of the comparison (``report``)."""
