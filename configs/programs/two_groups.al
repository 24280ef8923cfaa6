-- Two groups of joints moving in parallel, meeting on an event, then one move of the arm.
-- Run it with:  hal-hil run configs/programs/two_groups.al   (docs/language.md)

GROUP upper = j1_waist, j2_shoulder, j3_boom;
GROUP wrist = j4_wrist_roll, j5_wrist_pitch, j6_tool_roll;
EVENT upper_done;

COBEGIN
  BEGIN
    -- a run-type monitor of this branch: disabled again at the branch's END
    MONITOR boom_guard: ON ABS(ERROR(j3_boom)) > 50 mm EVERY 20 ms DO
      BEGIN STOP upper; PRINT "boom following error too large"; END;
    ENABLE boom_guard;
    MOVE upper TO (0.3 rad, -0.2 rad, 0.1 m) WITH DURATION = 1 s;
    PRINT "upper group in place";
    SIGNAL upper_done;
  END;
  BEGIN
    MOVE wrist TO (0.2 rad, 0.3 rad, -0.2 rad) WITH DURATION = 0.6 s;
    WAIT upper_done;          -- the wrist waits here for the upper group
    PRINT "wrist saw upper_done";
    MOVE wrist TO (0 rad, 0.1 rad, 0 rad) WITH DURATION = 0.5 s;
  END;
COEND;
MOVE ARM TO (0 deg, 0 deg, 50 mm, 0 deg, 0 deg, 0 deg) WITH DURATION = 1 s;
PRINT "done";
