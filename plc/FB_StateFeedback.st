(* FB_StateFeedback: the run-time update of benchctl.control.state_feedback.StateFeedbackController
   (thesis 5.2.2, contract version 3, nCtrlKind = 2). The design (model conversion to 1 kHz, delay
   states, dlqr / place, dlqe) is done by benchctl on the host; this FB gets its result: N = nSfStates
   (1..8), A (N x N), B, L (N x 1), C, K (1 x N), n_x (equilibrium state per unit angle), K_i, and the
   run-time scalars. Called once per 1 ms cycle (fDt = 0.001). Angles in rad; *_deg parameters
   converted as state_feedback.py does (math.radians / degrees). Keep this FB and state_feedback.py
   step() in step: the emulator rebuilds the Python controller from the matrices read back over ADS,
   and tests compare it with the simulator backend.

   Per cycle, in this order (state_feedback.py step()):
     first call after a reset: x := phi * n_x (observer at rest on the measured angle)
     y_hat := C x;  x := x + L (phi - y_hat)                     (measurement update)
     e := ref - phi; inside := |e| < deadband; zone := |e| < integral zone   (in deg)
     IF NOT inside THEN xi := xi + dt e;  IF NOT zone THEN xi := 0;  clamp xi to +-integral_limit_V / |K_i|
     v := -K (x - ref n_x) - K_i xi     (non-finite: 0)
     band := |K n_x| * radians(hysteresis_deg)
     dir := +1 if v > band, -1 if v < -band, else held; if still 0: +1 if e >= 0 else -1
     u := MIN(5 + u_open + |v|, u_max); inside: u := 5
     applied := 0 if inside else dir (u - 5);   x := A x + B applied      (time update)
     brake always released. *)
FUNCTION_BLOCK FB_StateFeedback
VAR_INPUT
    bReset         : BOOL;      (* TRUE: clear the state; with fPhiMeas, put the observer on that angle *)
    fPhiMeas       : LREAL;     (* rad *)
    fPhiRef        : LREAL;     (* rad *)
    nStates        : UDINT;     (* N, 1..8 *)
    aA             : ARRAY [0..7,0..7] OF LREAL;
    aB, aC, aL, aK, aNx : ARRAY [0..7] OF LREAL;
    fKi            : LREAL;
    fIZoneDeg, fILimitV, fUOpenV, fUMaxV, fHystDeg, fDeadbandDeg : LREAL;
END_VAR
VAR_OUTPUT
    nDir   : INT;
    fUProp : LREAL;
    bBrake : BOOL;
END_VAR
VAR
    aX, aXn : ARRAY [0..7] OF LREAL;
    fXi    : LREAL;
    nDirMem : INT;
    bInit  : BOOL;
    i, j, N : UDINT;
    fYHat, fInnov, fE, fEDeg, fV, fKp, fBand, fU, fApplied, fLim, fAcc : LREAL;
    bInside, bZone : BOOL;
END_VAR
VAR CONSTANT
    DT : LREAL := 0.001;
    U_CLOSED : LREAL := 5.0;
    DEG_PER_RAD : LREAL := 57.29577951308232;
    RAD_PER_DEG : LREAL := 0.017453292519943295;
END_VAR

N := MIN(nStates, 8);
IF bReset THEN
    FOR i := 0 TO 7 DO aX[i] := 0; END_FOR
    fXi := 0; nDirMem := 0;
    FOR i := 0 TO N - 1 DO aX[i] := fPhiMeas * aNx[i]; END_FOR   (* reset with the angle (MAIN always gives it) *)
    bInit := TRUE;
    nDir := 0; fUProp := U_CLOSED; bBrake := FALSE;
    RETURN;
END_IF
IF NOT bInit THEN
    FOR i := 0 TO N - 1 DO aX[i] := fPhiMeas * aNx[i]; END_FOR
    bInit := TRUE;
END_IF
(* measurement update *)
fYHat := 0;
FOR i := 0 TO N - 1 DO fYHat := fYHat + aC[i] * aX[i]; END_FOR
fInnov := fPhiMeas - fYHat;
FOR i := 0 TO N - 1 DO aX[i] := aX[i] + aL[i] * fInnov; END_FOR
(* error, dead band, integral *)
fE := fPhiRef - fPhiMeas;
fEDeg := fE * DEG_PER_RAD;
bInside := ABS(fEDeg) < fDeadbandDeg;
bZone := ABS(fEDeg) < fIZoneDeg;
IF NOT bInside THEN fXi := fXi + DT * fE; END_IF
IF NOT bZone THEN fXi := 0; END_IF
IF fKi <> 0 THEN
    fLim := fILimitV / ABS(fKi);
    fXi := LIMIT(-fLim, fXi, fLim);
END_IF
(* control law on the estimate, in error coordinates *)
fV := 0; fKp := 0;
FOR i := 0 TO N - 1 DO
    fV := fV + aK[i] * (aX[i] - fPhiRef * aNx[i]);
    fKp := fKp + aK[i] * aNx[i];
END_FOR
fV := -fV - fKi * fXi;
IF fV <> fV OR ABS(fV) > 1.0E300 THEN fV := 0; END_IF       (* NaN / inf: 0 *)
fBand := ABS(fKp) * fHystDeg * RAD_PER_DEG;
IF fV > fBand THEN nDirMem := 1; ELSIF fV < -fBand THEN nDirMem := -1; END_IF
IF nDirMem = 0 THEN IF fE >= 0 THEN nDirMem := 1; ELSE nDirMem := -1; END_IF END_IF
fU := MIN(U_CLOSED + fUOpenV + ABS(fV), fUMaxV);
IF bInside THEN fU := U_CLOSED; fApplied := 0; ELSE fApplied := INT_TO_LREAL(nDirMem) * (fU - U_CLOSED); END_IF
(* time update with the applied command *)
FOR i := 0 TO N - 1 DO
    fAcc := 0;
    FOR j := 0 TO N - 1 DO fAcc := fAcc + aA[i, j] * aX[j]; END_FOR
    aXn[i] := fAcc + aB[i] * fApplied;
END_FOR
FOR i := 0 TO N - 1 DO aX[i] := aXn[i]; END_FOR
nDir := nDirMem; fUProp := fU; bBrake := FALSE;
END_FUNCTION_BLOCK
