"""Audio2Rig: audio-driven facial animation as keys on a production rig's own controllers."""

__version__ = "0.1.0"
