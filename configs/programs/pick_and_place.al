-- Pick the block up from the table and put it down 200 mm to the left (issue 12).
-- Run with the hand: hal-hil run configs/programs/pick_and_place.al \
--   --config configs/robot_hand.yaml --rack configs/stanford_arm_hand.yaml
-- Where things are is said here, in frames (the scene is built from the same numbers:
-- configs/stanford_arm_hand.yaml's objects:). The tool frame is the grip centre between the
-- fingers, its x out of the hand: ROT(Y, 90 deg) points the hand down.

ROT down = ROT(Y, 90 deg);
FRAME block = FRAME(down, VECTOR(900, 0, 425) mm);    -- 5 mm above the block's centre
FRAME place = block + VECTOR(0, 200, 0) mm;          -- where it is to go

MOVE ARM TO (0 deg, 0 deg, 150 mm, 0 deg, 80 deg, 0 deg) WITH DURATION = 1.5 s;  -- ready
OPEN hand TO 70 mm;
MOVE ARM TO block WITH APPROACH = 100 mm WHERE DURATION = 1 s WITH DURATION = 3 s;
CENTER hand WITH FORCE = 20 N;                        -- close until the fingers hold it
AFFIX block TO hand;                                  -- from now on block moves with the hand
PRINT "holding with", GRIP(hand), "N, the fingers", OPENING(hand), "m apart";
MOVE ARM TO place WITH DEPARTURE = 100 mm WHERE DURATION = 1 s
  VIA (place + VECTOR(0, 0, 100) mm) WHERE DURATION = 1.5 s
    THEN PRINT "carrying: the wrist feels", FORCE(X), "N along the hand"
  WITH APPROACH = 100 mm WHERE DURATION = 1 s WITH DURATION = 4 s;
PRINT "the block is at", POS(block);                 -- carried there: where the hand is
OPEN hand TO 70 mm;                                   -- let go
UNFIX block;                                          -- it stays where it was put
MOVE ARM TO (place + VECTOR(0, 0, 100) mm) WITH DURATION = 1 s;
PRINT "placed at", POS(place), "and the block is at", POS(block);
