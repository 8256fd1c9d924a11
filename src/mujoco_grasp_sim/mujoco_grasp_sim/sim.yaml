# Physics options and trial settings shared by every object and gripper.
# Why these physics options (measured while building this project): MuJoCo's default
# pyramidal cone with impratio 1 lets a held object creep out of the pads in ~11 s;
# elliptic cones with impratio 10-100 reduce the creep below 1 mm; noslip iterations
# remove it.
physics:
  timestep: 0.002          # s; see bench.py (dt vs dt/2 agreement) and the report
  integrator: implicitfast # stable with stiff actuator damping; cheap
  cone: elliptic
  impratio: 10
  noslip_iterations: 2
  iterations: 50
  ls_iterations: 20
  gravity: [0.0, 0.0, -9.81]
table:
  # The table is the plane z = 0 of the sim world; wood/laminate on cardboard or plastic.
  friction: [0.5, 0.005, 0.0001]
hand_base:
  # The hand base follows a mocap body through a weld equality (open-loop pose control);
  # every hand body has gravcomp = 1 so gravity does not pull it off the planned path.
  weld_solref: [0.004, 1.0]
trial:
  stage0_clearance_m: 0.10   # Stage 0 pose: pre-grasp moved back this much along the approach
  stage0_settle_s: 0.3       # object settles on the table, hand open, before Stage I
  stage1_to_pregrasp_s: 0.8  # Stage I: Stage-0 pose -> pre-grasp (min-jerk)
  stage1_to_grasp_s: 1.2     # Stage I: pre-grasp -> grasp (min-jerk)
  stage2_close_s: 1.0        # Stage II: fixed closing time (deterministic)
  stage3_lift_s: 1.5         # Stage III: lift (min-jerk)
  hold_s: 15.0               # the paper: success is judged 15 s after Stage III
  # The hold ends early once its outcome is known: over the last hold_settled_window_s the
  # object moved less than hold_settled_motion_m and turned less than hold_settled_turn_deg,
  # and drifting on at 4x that rate to the end of the hold could not cross the success
  # tolerance (0 disables). Against the full 15 s hold: `grasp-eval bench sim` (hold check).
  hold_settled_window_s: 1.0
  hold_settled_motion_m: 1.0e-3
  hold_settled_turn_deg: 0.5
  success_tolerance_m: 0.05  # the paper: |d_final - d_ref| <= 5 cm
  # What counts as an approach collision, and whether it ends the trial, is the hand's
  # own (grippers/*.yaml, approach_collision): a rigid and a compliant hand differ there.
