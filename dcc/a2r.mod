+ Audio2Rig 0.1.0 .
PYTHONPATH+:=.
