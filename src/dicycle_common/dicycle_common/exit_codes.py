"""Every exit code a run can end with, by its verdict: the one table the plant's verdict, the
launcher and the runners read (docs/verdicts.md). Free of rclpy."""

EXIT_CODES = {
    "balanced": 0,
    "internal error": 1,  # the simulator refused a state, or a launcher's own failure
    "bad parameters": 2,  # the launcher's check or a node's
    "cannot write": 2,  # the launcher: the run's folder or files (a full disk, no permission)
    "fell": 3,
    "safe-stopped": 4,
    "stalled": 5,
    "node died": 6,  # the launcher's: a required node exited or failed to start
    "record incomplete": 9,  # the launcher's: a balanced run whose bag misses stamps of its grid
    "node hung": 8,  # the launcher's: a node stopped making progress (dicycle_launch.liveness)
    # analyse.py and the player: the bag was damaged, and what could be read was analysed or
    # replayed (the damage note says what was lost and where reading stopped)
    "damaged input": 7,
    "stopped": 130,  # the plant's account of a run a signal ended
    "stopped by signal": 130,  # the launcher's verdict of the same run
}
