-- A guarded move: the waist turns towards a post that configs/stanford_arm_obstacle.yaml
-- places in the simulated scene (the boom touches it at j1_waist = +0.356 rad); a wait-type
-- monitor on the waist's actual torque stops the move when it pushes on the post, the
-- conclusion reports where the arm stopped, and the program goes on: it backs off.
-- Run it with:
--   hal-hil run configs/programs/guarded.al --config configs/robot_guarded.yaml \
--     --rack configs/stanford_arm_obstacle.yaml
-- (robot_guarded.yaml maps the waist's 0x6077 into its TPDO2: TORQUE() reads it.)

SCALAR touched = 0;

MOVE j1_waist TO (0.6 rad) WITH DURATION = 3 s
  ON ABS(TORQUE(j1_waist)) > 40 N*m DO
    BEGIN
      STOP;                   -- at once, at servo level: the waist quick-stops
      touched = 1;
      PRINT "post touched at", THETA(j1_waist), "rad, torque", TORQUE(j1_waist), "N m";
    END;
IF touched == 1 THEN PRINT "guarded move stopped at the post" ELSE PRINT "no post found";
MOVE j1_waist TO (0.2 rad) WITH DURATION = 1 s;   -- back off
PRINT "backed off to", THETA(j1_waist);
