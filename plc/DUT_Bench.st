(* Data types of the bench contract (docs/plc-contract.md). *)
TYPE E_BenchState : (
    IDLE := 0,        (* outputs safe *)
    PRIMING := 1,     (* vent, preset encoder, fill until the shaft stalls *)
    RUNNING := 2,     (* closed-loop trial *)
    OPEN_LOOP := 3,   (* open-loop sequence *)
    HOLD := 4,        (* trial done, last outputs held (start: previous) *)
    FAULT := 5        (* safe state forced, nError says why *)
) INT;
END_TYPE

TYPE E_BenchCommand : (
    NONE := 0, CONFIGURE := 1, START_TRIAL := 2, START_OPEN_LOOP := 3,
    STOP := 4, RESET_FAULT := 5, RESET_LOG := 6
) UDINT;
END_TYPE

TYPE E_BenchError : (
    NONE := 0, WATCHDOG := 1, SUPPLY_OVERPRESSURE := 2, LIMIT_REJECTED := 3,
    RING_OVERRUN := 4, OL_UNDERRUN := 5, ESTOP := 6, IO_FAULT := 7,
    BAD_COMMAND := 8, HOST_SAFE := 9, NOT_CONFIGURED := 10
) UDINT;
END_TYPE

(* One log block: 100 samples x 17 columns, every value LREAL. Columns:
   0 n, 1 trial, 2 t [s], 3 phi [rad], 4 phi_ref [rad], 5 u_prop [V], 6 dir, 7 brake,
   8 p_supply, 9 p_a, 10 p_b, 11 p_exhaust [Pa abs], 12 torque [N m], 13 torque_drive [N m],
   14 p_a_valve, 15 p_b_valve, 16 p_exhaust_valve [Pa abs, NaN without sensor] *)
TYPE ST_LogBlock :
STRUCT
    aVal : ARRAY[0..99, 0..16] OF LREAL;
END_STRUCT
END_TYPE

(* One open-loop input block: 100 samples x 5 columns: u_prop [V], dir, brake, torque_drive [N m], phi_drive [rad, NaN free] *)
TYPE ST_OlBlock :
STRUCT
    aVal : ARRAY[0..99, 0..4] OF LREAL;
END_STRUCT
END_TYPE
