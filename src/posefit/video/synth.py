def add_synth_arguments(p): pass
