(* FB_Pid: the positioning PID of benchctl.control.pid.PidController, identical algorithm and parameters
   (thesis 5.2.1). Called once per 1 ms cycle (fDt = 0.001). Angles in rad at the interface, the gains
   act on degrees as in PidConfig. Keep this FB and pid.py in step: tests compare benchctl's Python
   controller with the emulator, which runs pid.py with the parameters read back over ADS.

   Discretisation (as pid.py): backward Euler integral, clamped to +-fILimitV (anti-windup) and frozen
   inside the dead band, cleared while |e| >= integral_zone_deg (conditional integration); first-order filtered derivative on the measurement (no set-point kick):
       a := dt*2*pi*fc / (1 + dt*2*pi*fc);  d := d + a*(-(phi_deg - phi_prev_deg)/dt - d)
   v := kp*e + i + kd*d.  Directional valves: side from sign(v) with a hysteresis band kp*hyst_deg; at the
   first cycle (no side yet) the side of the error. Proportional valve: u := MIN(5 + u_open + |v|, u_max),
   5 V (closed) inside the dead band. Brake: released. *)
FUNCTION_BLOCK FB_Pid
VAR_INPUT
    bReset     : BOOL;     (* rising edge: clear state, fPhiMeas is the previous angle *)
    fPhiMeas   : LREAL;    (* rad *)
    fPhiRef    : LREAL;    (* rad *)
    fKp        : LREAL;    (* V/deg *)
    fKi        : LREAL;    (* V/(deg s) *)
    fKd        : LREAL;    (* V s/deg *)
    fFilterHz  : LREAL;
    fILimitV   : LREAL;
    fIZoneDeg  : LREAL;    (* conditional integration: integrator cleared while |e| >= this *)
    fUOpenV    : LREAL;
    fUMaxV     : LREAL;
    fHystDeg   : LREAL;
    fDeadbandDeg : LREAL;
    fDt        : LREAL := 0.001;
END_VAR
VAR_OUTPUT
    nDir       : INT;      (* +1 A, -1 B *)
    fUProp     : LREAL;    (* V *)
    bBrake     : BOOL;
END_VAR
VAR
    fI, fD, fPhiPrevDeg : LREAL;
    bHavePrev  : BOOL;
    nSide      : INT;
    fE, fPhiDeg, fPrev, fA, fV, fBand : LREAL;
    bInside    : BOOL;
END_VAR
VAR CONSTANT
    RAD2DEG : LREAL := 57.295779513082320876798154814105;
    PI2     : LREAL := 6.283185307179586476925286766559;
END_VAR

IF bReset THEN
    fI := 0; fD := 0; nSide := 0;
    fPhiPrevDeg := fPhiMeas * RAD2DEG; bHavePrev := TRUE;
    RETURN;
END_IF
fE := (fPhiRef - fPhiMeas) * RAD2DEG;
fPhiDeg := fPhiMeas * RAD2DEG;
IF bHavePrev THEN fPrev := fPhiPrevDeg; ELSE fPrev := fPhiDeg; END_IF
fPhiPrevDeg := fPhiDeg; bHavePrev := TRUE;
fA := fDt * PI2 * fFilterHz;
fA := fA / (1.0 + fA);
fD := fD + fA * (-(fPhiDeg - fPrev) / fDt - fD);
bInside := ABS(fE) < fDeadbandDeg;
IF fKi > 0 THEN
    IF NOT bInside THEN fI := fI + fKi * fE * fDt; END_IF
    IF ABS(fE) >= fIZoneDeg THEN fI := 0; END_IF
    fI := LIMIT(-fILimitV, fI, fILimitV);
END_IF
fV := fKp * fE + fI + fKd * fD;
fBand := fKp * fHystDeg;
IF fV > fBand THEN nSide := 1;
ELSIF fV < -fBand THEN nSide := -1;
END_IF
IF nSide = 0 THEN
    IF fE >= 0 THEN nSide := 1; ELSE nSide := -1; END_IF
END_IF
nDir := nSide;
fUProp := MIN(SAFE_U_PROP_V + fUOpenV + ABS(fV), fUMaxV);
IF bInside THEN fUProp := SAFE_U_PROP_V; END_IF
bBrake := FALSE;
END_FUNCTION_BLOCK
