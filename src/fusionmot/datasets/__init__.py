"""Dataset readers and writers. :mod:`fusionmot.datasets.kitti` holds KITTI tracking.

Import submodules explicitly (``from fusionmot.datasets.kitti import read_calib``); nothing heavy
is imported here.
"""
