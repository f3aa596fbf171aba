"""3D views of frames, trajectories and progress with rerun (``pip install 'afford[viz]'``).

``afford view DATASET`` logs recorded episodes (:func:`log_dataset`); ``--view`` on
``afford run`` / ``afford record`` streams a live run (:class:`RunView`). Either
spawns the rerun viewer or saves an ``.rrd`` file that ``rerun FILE.rrd`` opens.
Entity paths are listed in ``afford.viz.frames_view``.
"""

from afford.viz.frames_view import FrameView, RunView, log_dataset, log_episode

__all__ = ["FrameView", "RunView", "log_dataset", "log_episode"]
