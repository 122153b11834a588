"""The demo show: a generated, reproducible show to train on."""
