"""The binding rules of an FMU to the plant (controller_client/fmu/binding.py, step.py), on
variable lists written out by hand: no FMU needed."""
import pytest

from controller_client.fmu.binding import BindingError, Variable, bind, split_params, starts_for
from controller_client.fmu.step import step_notes

VARS = [Variable("kp", "parameter", "Real", 0), Variable("n", "parameter", "Integer", 1),
        Variable("z_head", "input", "Real", 2), Variable("speed", "input", "Real", 3, start="0.5"),
        Variable("force", "output", "Real", 4), Variable("debug", "output", "Real", 5),
        Variable("state", "local", "Real", 6)]
MEAS = ["x", "v", "z_head", "vz_frame"]


def test_inputs_by_name_and_by_mapping_outputs_in_control_order():
    b = bind("c.fmu", VARS, MEAS, ["force"], {"speed": "v"}, {})
    assert b.input_vrs == (2, 3) and b.input_index == (2, 1) and b.output_vrs == (4,)
    assert b.unfed == () and b.notes("c.fmu") == []
    b = bind("c.fmu", VARS, MEAS, ["force"], {"speed": "v"}, {"debug": "force"})
    assert b.output_vrs == (5,)


def test_an_input_no_measurement_feeds_keeps_its_start_value_and_the_notes_say_so():
    b = bind("c.fmu", VARS, MEAS, ["force"], {}, {})
    assert b.input_vrs == (2,) and [v.name for v in b.unfed] == ["speed"]
    [note] = b.notes("c.fmu")
    assert "FMU c.fmu: 1 input(s) not fed by the plant; they keep their start values: speed = 0.5" in note
    assert 'inputs = {FMU_INPUT = "MEASUREMENT"}' in note
    none = bind("c.fmu", [Variable("a", "input", "Real", 0), Variable("force", "output", "Real", 1)],
                MEAS, ["force"], {}, {})
    assert none.input_vrs == () and "no input is fed by the plant" in none.notes("c.fmu")[0]


def test_a_control_with_no_output_says_how_to_map_one():
    with pytest.raises(BindingError, match=r"no output gives the control 'u'.*outputs = \{FMU_OUTPUT = \"u\"\}"):
        bind("c.fmu", VARS, MEAS, ["u"], {"speed": "v"}, {})


@pytest.mark.parametrize("inputs, outputs, message", [
    ({"nope": "v"}, {}, "inputs maps 'nope', which is not one of its inputs: speed, z_head"),
    ({"speed": "nope"}, {}, "maps 'speed' to 'nope', which the plant does not have"),
    ({"speed": "v"}, {"state": "force"}, "outputs maps 'state', which is not one of its outputs"),
])
def test_a_bad_mapping_is_refused(inputs, outputs, message):
    with pytest.raises(BindingError, match=message):
        bind("c.fmu", VARS, MEAS, ["force"], inputs, outputs)


# The Reference FMUs' Feedthrough, in short: one variable of each kind per type.
TYPED = [Variable("i32_in", "input", "Int32", 0, start="0"), Variable("b_in", "input", "Boolean", 1, start="false"),
         Variable("f32_in", "input", "Float32", 2, start="0"), Variable("x", "input", "Int32", 3, start="7"),
         Variable("arr_in", "input", "Float64", 4, array=True),
         *(Variable(f"{t.lower()}_out", "output", t, 10 + i) for i, t in enumerate(
             ("Float32", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Integer", "Boolean",
              "Int64", "UInt64", "Enumeration", "String", "Binary", "Float64"))),
         Variable("arr_out", "output", "Float64", 40, array=True)]


@pytest.mark.parametrize("fmu_type", ["Float32", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Integer",
                                      "Boolean", "Float64"])
def test_an_output_of_a_type_every_value_of_which_is_a_double_gives_a_control(fmu_type):
    b = bind("c.fmu", TYPED, MEAS, ["force"], {}, {f"{fmu_type.lower()}_out": "force"})
    assert b.output_types == (fmu_type,)


@pytest.mark.parametrize("name, why", [
    ("int64_out", "Int64, which no double control holds exactly"),
    ("uint64_out", "UInt64, which no double"), ("enumeration_out", "Enumeration"), ("string_out", "String"),
    ("binary_out", "Binary"), ("arr_out", "an array of Float64")])
def test_an_output_that_has_no_exact_double_is_refused_by_name(name, why):
    with pytest.raises(BindingError, match=f"output '{name}' is {why}"):
        bind("c.fmu", TYPED, MEAS, ["force"], {}, {name: "force"})


@pytest.mark.parametrize("name, what", [("i32_in", "Int32"), ("b_in", "Boolean"), ("f32_in", "Float32"),
                                        ("arr_in", "an array of Float64")])
def test_a_measurement_mapped_into_a_non_double_input_is_refused_by_name(name, what):
    with pytest.raises(BindingError, match=f"inputs maps '{name}' \\({what}\\) to the measurement 'v', a double, "
                                           f"which {what} does not hold exactly"):
        bind("c.fmu", TYPED, MEAS, ["force"], {name: "v"}, {"float64_out": "force"})


def test_a_non_double_input_named_like_a_measurement_keeps_its_start_value_and_says_why():
    b = bind("c.fmu", TYPED, MEAS, ["force"], {}, {"float64_out": "force"})
    assert b.input_vrs == () and "x" in [v.name for v in b.unfed]
    assert "x = 7 (named like the measurement 'x', but Int32: a double does not convert exactly)" in \
        b.notes("c.fmu")[0]


def test_start_values_go_to_parameters_of_that_name_and_type():
    starts = starts_for("c.fmu", VARS, {"kp": 1500.0, "n": 3})
    assert [(s.var.name, s.value) for s in starts] == [("kp", 1500.0), ("n", 3)]
    with pytest.raises(BindingError, match="no parameter 'kd' to set; its parameters: kp, n"):
        starts_for("c.fmu", VARS, {"kd": 1.0})
    with pytest.raises(BindingError, match="no parameter 'z_head'"):  # an input is no parameter
        starts_for("c.fmu", VARS, {"z_head": 1.0})
    with pytest.raises(BindingError, match=r"'n' \(Integer\) cannot take 2.5"):
        starts_for("c.fmu", VARS, {"n": 2.5})


def test_start_values_of_narrow_types_are_taken_only_exactly():
    params = [Variable("i8", "parameter", "Int8", 0), Variable("f32", "parameter", "Float32", 1),
              Variable("b", "parameter", "Boolean", 2)]
    assert [s.value for s in starts_for("c.fmu", params, {"i8": -128, "f32": 0.5, "b": True})] == [-128, 0.5, True]
    with pytest.raises(BindingError, match=r"'i8' \(Int8\) takes -128..127, not 128"):
        starts_for("c.fmu", params, {"i8": 128})
    with pytest.raises(BindingError, match=r"'f32' is Float32, which holds 0.1 only rounded; the nearest "
                                           r"Float32 is 0.10000000149011612"):
        starts_for("c.fmu", params, {"f32": 0.1})
    with pytest.raises(BindingError, match=r"'b' \(Boolean\) cannot take 1"):
        starts_for("c.fmu", params, {"b": 1})


def test_split_params_takes_the_mappings_out():
    assert split_params({"inputs": {"a": "x"}, "kp": 1.0}) == ({"a": "x"}, {}, {"kp": 1.0})
    with pytest.raises(BindingError, match="inputs must be a table"):
        split_params({"inputs": ["a"]})


@pytest.mark.parametrize("h", [None, 0.001, 0.00025, 1e-4])
def test_a_fixed_internal_step_that_divides_dt_needs_no_word(h):
    assert step_notes("c.fmu", 0.001, h) == []


@pytest.mark.parametrize("h, every, hz", [(0.002, 2, "500"), (0.1, 100, "10"), (1.0, 1000, "1")])
def test_a_coarser_fixed_internal_step_on_the_dt_grid_runs_with_a_warning(h, every, hz):
    [warning] = step_notes("c.fmu", 0.001, h)
    assert f"steps internally at {h:g} s, coarser than the plant's dt = 0.001 s" in warning
    assert f"changes only every {every} plant steps (a staircase at {hz} Hz" in warning


@pytest.mark.parametrize("h, dt, advice", [(0.0004, 0.001, "0.0008"), (0.0015, 0.001, "0.00075"),
                                           (0.15, 0.004, "0.00394736842105"), (0.3, 0.007, "0.00697674418605")])
def test_a_fixed_internal_step_off_the_dt_grid_is_refused_with_a_dt_the_scenario_check_accepts(h, dt, advice):
    with pytest.raises(BindingError, match=f"steps internally at {h:g} s, and the plant's dt = {dt:g} s is neither "
                                           "a whole multiple nor a whole fraction") as e:
        step_notes("c.fmu", dt, h)
    assert f"set run.dt = {advice} s" in str(e.value)
    good = float(advice)
    assert 1e-6 <= good <= 0.01 and step_notes("c.fmu", good, h) == [] or "coarser" in step_notes("c.fmu", good, h)[0]


def test_an_fmi2_default_step_coarser_than_dt_is_said_not_refused():
    [note] = step_notes("c.fmu", 0.001, None, default_step=0.1)
    assert "default experiment steps at 0.1 s, coarser than the plant's dt = 0.001 s" in note
    assert step_notes("c.fmu", 0.001, None, default_step=0.001) == []
