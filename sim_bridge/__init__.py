"""The plant side: joints (rigid-body now, MuJoCo next) and the rack of drive nodes."""
