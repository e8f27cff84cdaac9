"""Settings once: every field the kernels read (OptionData) comes from one table (OPTION_DATA),
each from a field of Option or Limits that options() fills from ControlSettings."""

import dataclasses

from manip.kernels.types import Limits, Option, OptionData

from manip.control.settings import OPTION_DATA, option_data, options
from manip.method.methods import FAST, PERSIST, preset_control


def test_every_kernel_option_is_read_from_one_named_setting():
    assert set(OPTION_DATA) == set(OptionData.vars)
    fields = {
        "option": {f.name for f in dataclasses.fields(Option)},
        "limits": {f.name for f in dataclasses.fields(Limits)},
    }
    for name, (where, field) in OPTION_DATA.items():
        assert field in fields[where], (name, where, field)


def test_option_data_carries_each_setting():
    for settings in (FAST, PERSIST, preset_control("paper"), preset_control("slide-explore")):
        option, limits, _ = options(settings)
        data = option_data(option, limits)
        assert (data.nsweep, data.nadvance) == (settings.sweeps, settings.advance)
        assert (data.stall_window, data.budget, data.freeze) == (
            settings.stall,
            settings.budget,
            settings.freeze,
        )
        assert (data.shake_after, data.shake_len) == settings.shake
        assert data.enable == int(option.enable) and data.proposal == int(option.proposal)
        assert data.cap == settings.cap and data.net_room == settings.net_room
