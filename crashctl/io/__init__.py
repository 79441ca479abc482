"""Crash-test data in and out: one module per file format, and atomic outputs.

Every reader returns a `crashctl.pulse.Pulse`: acceleration in m/s² on a
uniformly sampled time base [s], impact speed [m/s] and test mass [kg] where
the source gives them (arguments override the file), and a
`crashctl.pulse.ChannelInfo` saying which channel it is and in which unit it
was stored. Malformed input of any kind raises
`crashctl.errors.CrashDataError` (a `ValueError`) naming the file and, where
there is one, the line.

Reading is bounded: only regular files are opened (a FIFO or a device is
refused, never waited on), a file or archive member larger than
`common.MAX_FILE_BYTES` (200 MiB) is refused and never read past that limit,
a zip archive is unpacked, member by member and within limits, only into a
temporary folder, and a value no crash test produces (an acceleration above
`common.MAX_ACCELERATION`, 10^6 m/s², a time beyond `common.MAX_TIME`,
10^4 s, ...) is refused with its line. Numbers are plain decimals
(``-1.5e3``; not ``-1_0``).

Modules
-------
nhtsa
    NHTSA EV5 ASCII downloads (`read_nhtsa`): the ``vNNNNN.EV5``
    specification, its channel files ``vNNNNN.CCC`` and the TSV download.
mme
    ISO-MME 1.6, ISO/TS 13499 (`read_mme`, `write_mme`), folder or .zip,
    with the standard header (``Data format edition number``,
    ``Velocity test object 1``, ``Mass test object 1``, ...).
table
    CSV and other delimited tables (`read_csv`).
crashtest
    A test in any of these formats (`read_test`) and its pulse prepared for
    fitting (`prepare_test`).
builtin
    Where the shipped NHTSA test 10146 is, and `BUILTIN`, its name.
common
    What the readers share: the limits, units, files and zip archives,
    numbers, time bases.
atomic
    Files and folders written whole or not at all (`atomic_file`,
    `replace_folder`, `savefig`, ...), for every output crashctl writes.

Examples
--------
>>> from crashctl.io import read_test
>>> pulse, source = read_test(BUILTIN)
>>> pulse.channel.label, pulse.sampling_rate
('093 LEFT REAR SEAT CROSSMEMBER X', 10000.0)
"""

from .builtin import BUILTIN
from .crashtest import prepare_test, read_test
from .mme import read_mme, write_mme
from .nhtsa import read_nhtsa
from .table import read_csv

__all__ = ["read_nhtsa", "read_mme", "write_mme", "read_csv", "read_test", "prepare_test",
           "BUILTIN"]
