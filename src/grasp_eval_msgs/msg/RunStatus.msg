# State of a run as the bridge sees it, on /grasp_eval/run_status (transient local).
# The explicit end of a run: state == STATE_DONE once the metrics node has acknowledged every
# trial of every pose pair as recorded in the trials table (or errored) on
# /grasp_eval/trials_recorded (TrialsRecorded).

uint8 STATE_STARTING = 0        # waiting for workers and subscribers
uint8 STATE_RUNNING = 1         # dispatching pose pairs
uint8 STATE_DONE = 2            # every trial answered and acknowledged as recorded
uint8 STATE_ABORTED = 3         # stopped before the end (signal or error)

std_msgs/Header header          # stamp: when sent
string run_id                   # evaluation run
uint8 state                     # one of STATE_*
uint64 pose_pairs_total         # pose pairs in the run so far (live mode: grows as frames play)
uint64 pose_pairs_dispatched    # sent to a worker at least once
uint64 pose_pairs_done          # all their grippers answered
uint64 estimates_rejected       # live mode: estimates not evaluated (late, unknown stamp, malformed)
string message                  # human-readable detail (STARTING: what it waits for; live: progress)
