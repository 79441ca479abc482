"""Named defaults shared across crashctl (one place to read and change them)."""

#: SAE J211 channel frequency class a vehicle pulse is filtered with before it is integrated
CFC = 60
#: samples of a model response's default time grid
RESPONSE_SAMPLES = 2001
#: at least this many samples per period of the fastest oscillation on a default grid
SAMPLES_PER_PERIOD = 16
#: at most this many samples on a default grid
MAX_SAMPLES = 100_001
