"""Writing outputs so that ddmr never loses a file it did not write.

Every command writes its output (a results directory or one file) under a hidden
temporary name beside its destination and renames it into place when complete, so an
interrupted command leaves nothing that looks finished. Around that:

- **Only its own files are ever removed.** A results directory holds a manifest,
  ``.ddmr.json``, listing every file ddmr wrote into it with its size and sha256; files
  a command writes into the directory later (a sweep's chunks, a study's database) are
  appended, with theirs, to its journal ``.ddmr.journal``. An existing ``--out`` that is
  not a ddmr results directory is refused; one that is is replaced only with
  ``force=True`` (``--force``), and only if every file under it is still, byte for byte,
  one that ddmr wrote there: a file the user added, edited, or linked in (nothing is
  followed through a symbolic link) is theirs, and the replacement is refused, naming
  it. An existing empty directory may be used. An existing output *file* is replaced
  only with ``force``, and never when it is also an input of the command.
- **One writer at a time.** The temporary ``.NAME.partial`` is the claim on ``NAME``: it
  carries an advisory lock (``fcntl.flock``) for as long as its process runs, so a second
  command writing to the same destination refuses at once, while a claim left by a killed
  process (unlocked) is cleared by the next command. A command that goes on writing into
  a finished directory (a sweep, a tuning study) holds the lock of its ``.ddmr.lock``
  (:func:`hold`), which stops any other command replacing it meanwhile.
- **Checked before the work.** The claim is made (the destination checked, the temporary
  output created) before a command simulates anything, so an unwritable or refused
  destination costs nothing. A destination given as a symbolic link is resolved first.

Problems are :class:`OutputError`, one line naming the option and the path.

The writing is split by concern: :mod:`.manifest` (what ddmr wrote), :mod:`.claims` (one
writer at a time) and :mod:`.destination` (claiming an output and putting it in place);
every name is importable from here.
"""

import os  # noqa: F401 (``ddmr.analysis.outputs.os``, as before the split: tests patch ``os.access`` through it)

from .claims import HELD, OutputError, hold, is_held
from .destination import Target, atomic_file, check_output_file, free_bytes, output_directory, output_file, said
from .manifest import (JOURNAL, MANIFEST, MANIFEST_FORMAT, digest, foreign_files, read_manifest, record, record_file,
                       remove_owned)

__all__ = ["HELD", "JOURNAL", "MANIFEST", "MANIFEST_FORMAT", "OutputError", "Target", "atomic_file",
           "check_output_file", "digest", "foreign_files", "free_bytes", "hold", "is_held", "output_directory",
           "output_file", "read_manifest", "record", "record_file", "remove_owned", "said"]
