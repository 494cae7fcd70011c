"""Linux Comedi DAQ backend for the Sensoray 526 (Table 3.10), through ctypes to libcomedi.

No ROS here.  :func:`open_comedi` raises :class:`DaqUnavailableError` with a
message naming what is missing (the ``/dev/comedi*`` device file or the
library) so that ``bbh_hw`` fails its configure transition cleanly on a
machine without the board.

Converter maths (pure, unit-tested): a comedi range ``[min_v, max_v]`` maps
raw codes 0..maxdata linearly; 16-bit ±10 V on the Sensoray 526 (Table 3.10).
"""
from __future__ import annotations

import ctypes
import ctypes.util
import os
import pathlib
from typing import Callable

import numpy as np

# comedi.h constants
SUBD_AI, SUBD_AO, SUBD_COUNTER = 1, 2, 6
AREF_GROUND = 0


class DaqUnavailableError(RuntimeError):
    """The Comedi device or library is missing or cannot be opened."""


class DaqIoError(RuntimeError):
    """A read or write on an open Comedi device failed."""


def raw_to_volts(raw, maxdata: int, min_v: float, max_v: float) -> np.ndarray:
    """Raw converter codes -> volts for a comedi range (linear, code 0 = min_v)."""
    return min_v + (max_v - min_v) * np.asarray(raw, dtype=float) / maxdata


def volts_to_raw(volts, maxdata: int, min_v: float, max_v: float) -> np.ndarray:
    """Volts -> nearest raw code, clamped to 0..maxdata."""
    code = np.rint((np.asarray(volts, dtype=float) - min_v) / (max_v - min_v) * maxdata)
    return np.clip(code, 0, maxdata).astype(np.int64)


class _Range(ctypes.Structure):
    _fields_ = [('min', ctypes.c_double), ('max', ctypes.c_double), ('unit', ctypes.c_uint)]


def _load_library(find: Callable[[str], str | None] = ctypes.util.find_library):
    name = find('comedi')
    if name is None:
        raise DaqUnavailableError(
            'libcomedi not found (ctypes.util.find_library("comedi") returned None): install '
            'the Comedi library (Debian: libcomedi0 / python3-comedilib)')
    try:
        lib = ctypes.CDLL(name)
    except OSError as exc:
        raise DaqUnavailableError(f'cannot load libcomedi {name!r}: {exc}') from None
    lib.comedi_open.restype = ctypes.c_void_p
    lib.comedi_open.argtypes = [ctypes.c_char_p]
    lib.comedi_close.argtypes = [ctypes.c_void_p]
    lib.comedi_find_subdevice_by_type.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_uint]
    lib.comedi_get_maxdata.restype = ctypes.c_uint
    lib.comedi_get_maxdata.argtypes = [ctypes.c_void_p, ctypes.c_uint, ctypes.c_uint]
    lib.comedi_get_range.restype = ctypes.POINTER(_Range)
    lib.comedi_get_range.argtypes = [ctypes.c_void_p, ctypes.c_uint, ctypes.c_uint,
                                     ctypes.c_uint]
    lib.comedi_data_read.argtypes = [ctypes.c_void_p, ctypes.c_uint, ctypes.c_uint,
                                     ctypes.c_uint, ctypes.c_uint, ctypes.POINTER(ctypes.c_uint)]
    lib.comedi_data_write.argtypes = [ctypes.c_void_p, ctypes.c_uint, ctypes.c_uint,
                                      ctypes.c_uint, ctypes.c_uint, ctypes.c_uint]
    lib.comedi_errno.restype = ctypes.c_int
    lib.comedi_strerror.restype = ctypes.c_char_p
    lib.comedi_strerror.argtypes = [ctypes.c_int]
    return lib


class ComediDaq:
    """One opened Comedi board: analog in/out (range 0 of each channel) and counters.

    :param device: device file, e.g. ``/dev/comedi0``.
    :param analog_in_channels, analog_out_channels, encoder_channels: channel
        counts used (Table 3.10: 8 AI, 4 AO, 4 counters).
    """

    def __init__(self, lib, handle, device: str, analog_in_channels: int,
                 analog_out_channels: int, encoder_channels: int):
        self._lib = lib
        self._h = handle
        self.device = device
        self._ai = self._subdevice(SUBD_AI, 'analog input')
        self._ao = self._subdevice(SUBD_AO, 'analog output')
        self._ctr = self._subdevice(SUBD_COUNTER, 'counter') if encoder_channels else None
        self._ai_conv = [self._conversion(self._ai, c) for c in range(analog_in_channels)]
        self._ao_conv = [self._conversion(self._ao, c) for c in range(analog_out_channels)]
        self._n_ctr = encoder_channels
        self._word = ctypes.c_uint(0)

    def _error(self) -> str:
        return self._lib.comedi_strerror(self._lib.comedi_errno()).decode(errors='replace')

    def _subdevice(self, kind: int, label: str) -> int:
        sub = self._lib.comedi_find_subdevice_by_type(self._h, kind, 0)
        if sub < 0:
            raise DaqUnavailableError(f'{self.device} has no {label} subdevice ({self._error()})')
        return sub

    def _conversion(self, sub: int, chan: int) -> tuple[int, float, float]:
        maxdata = self._lib.comedi_get_maxdata(self._h, sub, chan)
        rng = self._lib.comedi_get_range(self._h, sub, chan, 0)
        if not rng or maxdata == 0:
            raise DaqUnavailableError(f'{self.device} subdevice {sub} channel {chan}: no range '
                                      f'information ({self._error()})')
        return int(maxdata), float(rng.contents.min), float(rng.contents.max)

    def _read(self, sub: int, chan: int) -> int:
        if self._lib.comedi_data_read(self._h, sub, chan, 0, AREF_GROUND,
                                      ctypes.byref(self._word)) < 0:
            raise DaqIoError(f'{self.device}: read of subdevice {sub} channel {chan} failed '
                             f'({self._error()})')
        return int(self._word.value)

    def read_analog_v(self) -> np.ndarray:
        """All analog inputs [V], shape (analog_in_channels,)."""
        return np.array([raw_to_volts(self._read(self._ai, c), *conv)
                         for c, conv in enumerate(self._ai_conv)], dtype=float)

    def read_counters(self) -> np.ndarray:
        """Raw 24-bit counter values, shape (encoder_channels,)."""
        if self._ctr is None:
            return np.zeros(0, dtype=np.int64)
        return np.array([self._read(self._ctr, c) for c in range(self._n_ctr)], dtype=np.int64)

    def write_analog_v(self, volts) -> None:
        """Write every analog output [V], shape (analog_out_channels,)."""
        for c, (v, conv) in enumerate(zip(np.asarray(volts, dtype=float), self._ao_conv)):
            code = int(volts_to_raw(v, *conv))
            if self._lib.comedi_data_write(self._h, self._ao, c, 0, AREF_GROUND, code) < 0:
                raise DaqIoError(f'{self.device}: write of analog output {c} failed '
                                 f'({self._error()})')

    def close(self) -> None:
        if self._h:
            self._lib.comedi_close(self._h)
            self._h = None


def open_comedi(device: str, analog_in_channels: int, analog_out_channels: int,
                encoder_channels: int, find_library=ctypes.util.find_library) -> ComediDaq:
    """Open a Comedi board, or raise :class:`DaqUnavailableError` naming what is missing."""
    problems = []
    if not pathlib.Path(device).exists():
        present = sorted(str(p) for p in pathlib.Path('/dev').glob('comedi*'))
        problems.append(f'device {device} does not exist (present: {", ".join(present) or "no /dev/comedi* at all"}; '
                        'is the comedi driver for the Sensoray 526 (s526) loaded?)')
    try:
        lib = _load_library(find_library)
    except DaqUnavailableError as exc:
        problems.append(str(exc))
        lib = None
    if problems:
        raise DaqUnavailableError('comedi backend unavailable: ' + '; '.join(problems))
    handle = lib.comedi_open(os.fsencode(device))
    if not handle:
        raise DaqUnavailableError(f'comedi_open({device}) failed: '
                                  f'{lib.comedi_strerror(lib.comedi_errno()).decode()}')
    try:
        return ComediDaq(lib, handle, device, analog_in_channels, analog_out_channels,
                         encoder_channels)
    except Exception:
        lib.comedi_close(handle)
        raise
