-- A multi-via move of the whole arm, with THEN code at each via.
-- Run it with:  hal-hil run configs/programs/via_then.al   (docs/language.md)
-- The arm starts at 0 on every joint (the boom j3_boom at 0 m, its lower limit).

SCALAR vias = 0;              -- vias reached, counted by the THEN code
SCALAR reach = 0.1 m;         -- the boom's goal: a variable, read by PREPARE_MOVE at run time

PRINT "start, boom goal", reach;
MOVE ARM TO (0.2 rad, -0.1 rad, reach, 0.1 rad, 0.2 rad, -0.2 rad)
  VIA (5 deg, 5 deg, 40 mm, 0 deg, 5 deg, 0 deg) WHERE DURATION = 0.6 s
    THEN BEGIN
      vias = vias + 1;
      PRINT "via 1 at", TIME(), "s, waist at", THETA(j1_waist);
    END
  VIA (10 deg, 0 deg, 70 mm, 5 deg, 10 deg, -5 deg) WHERE DURATION = 0.6 s
    THEN BEGIN
      vias = vias + 1;
      PRINT "via 2, boom at", THETA(j3_boom);
    END
  WITH DURATION = 2 s;        -- the goal's own segment gets the rest: 0.8 s
IF vias == 2 THEN PRINT "both vias reached" ELSE PRINT "vias reached:", vias;
