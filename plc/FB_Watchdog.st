(* FB_Watchdog: benchctl's heartbeat. nHostHeartbeat must change at least every nWatchdogMs
   (clamped 50..5000 ms). While outputs are live (state not IDLE or FAULT), a stale heartbeat trips:
   the caller forces the safe state and nError := WATCHDOG. This is what stops the bench when benchctl
   dies, hangs, or loses the link: the PLC needs nobody to tell it. The PLC's own heartbeat
   (nPlcHeartbeat, +1 per cycle) is the other direction: benchctl faults when it stops advancing. *)
FUNCTION_BLOCK FB_Watchdog
VAR_INPUT
    bArmed : BOOL;         (* outputs live *)
END_VAR
VAR_OUTPUT
    bTrip  : BOOL;
END_VAR
VAR
    nLast  : UDINT;
    tonStale : TON;
END_VAR

tonStale(IN := bArmed AND (GVL_Bench.nHostHeartbeat = nLast),
         PT := UDINT_TO_TIME(LIMIT(50, GVL_Bench.nWatchdogMs, 5000)));
IF GVL_Bench.nHostHeartbeat <> nLast THEN
    nLast := GVL_Bench.nHostHeartbeat;
    tonStale(IN := FALSE);
END_IF
bTrip := tonStale.Q;
END_FUNCTION_BLOCK
