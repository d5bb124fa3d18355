(* FB_RingLogger: one sample per cycle into GVL_Bench.aLog (docs/plc-contract.md, "Ring buffers").
   Sample n goes to aLog[(n / BLOCK_LEN) MOD LOG_BLOCKS].aVal[n MOD BLOCK_LEN, *]; its column 0 holds n,
   so the host can prove every sample it reads is the one it expects. nWriteIdx is advanced only after the
   whole row is written, so every sample below nWriteIdx is complete when the host reads it.
   The ring must never lap the host: if nWriteIdx - nReadIdx >= LOG_BLOCKS * BLOCK_LEN the logger refuses
   the sample and raises RING_OVERRUN (the caller goes to the safe state) instead of overwriting. *)
FUNCTION_BLOCK FB_RingLogger
VAR_INPUT
    aRow : ARRAY[0..16] OF LREAL;   (* columns 1..16; column 0 is filled here *)
END_VAR
VAR_OUTPUT
    bOverrun : BOOL;
END_VAR
VAR
    nB, nI, c : UDINT;
END_VAR

bOverrun := (GVL_Bench.nWriteIdx - GVL_Bench.nReadIdx) >= LOG_BLOCKS * BLOCK_LEN;
IF bOverrun THEN
    RETURN;
END_IF
nB := (GVL_Bench.nWriteIdx / BLOCK_LEN) MOD LOG_BLOCKS;
nI := GVL_Bench.nWriteIdx MOD BLOCK_LEN;
GVL_Bench.aLog[nB].aVal[nI, 0] := UDINT_TO_LREAL(GVL_Bench.nWriteIdx);
FOR c := 1 TO 16 DO
    GVL_Bench.aLog[nB].aVal[nI, c] := aRow[c];
END_FOR
GVL_Bench.nWriteIdx := GVL_Bench.nWriteIdx + 1;   (* publish after the row *)
END_FUNCTION_BLOCK
