"""ProgressSwitch: threshold, the progress-rise limit, debounce, peak progress."""

from afford.compose import ProgressSwitch


def _steps_to_switch(switch, progress):
    for k, p in enumerate(progress, start=1):
        if switch.update(p):
            return k
    return None


def test_without_a_rise_limit_the_first_crossing_switches():
    assert _steps_to_switch(ProgressSwitch(0.5), [0.1, 0.3, 0.49, 0.5, 0.2]) == 4


def test_a_jump_to_done_must_keep_its_lead_while_the_level_rises():
    switch = ProgressSwitch(0.5, rise=0.05)
    # 0.05 a step: ten steps reach 0.49999999999999994, the eleventh 0.55
    assert _steps_to_switch(switch, [1.0] * 20) == 11
    assert switch.peak == 1.0


def test_the_level_falls_freely():
    switch = ProgressSwitch(0.9, rise=0.2)
    for p in (1.0, 1.0, 1.0):
        switch.update(p)
    assert abs(switch.level - 0.6) < 1e-12
    switch.update(0.1)
    assert switch.level == 0.1 and switch.above == 0


def test_debounce_needs_consecutive_steps_at_or_above_the_threshold():
    switch = ProgressSwitch(0.5, debounce=3)
    assert _steps_to_switch(switch, [0.6, 0.7, 0.4, 0.6, 0.6]) is None  # a dip starts the count again
    assert switch.above == 2 and switch.update(0.5)  # the third in a row


def test_peak_is_the_highest_predicted_progress_even_without_a_switch():
    switch = ProgressSwitch(0.95, rise=0.05)
    assert _steps_to_switch(switch, [0.2, 0.8, 0.3]) is None
    assert switch.peak == 0.8
