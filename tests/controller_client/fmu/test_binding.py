"""The binding rules of an FMU to the plant (controller_client/fmu/binding.py), on variable
lists written out by hand: no FMU needed."""
import pytest

from controller_client.fmu.binding import BindingError, Variable, bind, check_step, split_params, starts_for

VARS = [Variable("kp", "parameter", "Real", 0), Variable("n", "parameter", "Integer", 1),
        Variable("z_head", "input", "Real", 2), Variable("speed", "input", "Real", 3),
        Variable("force", "output", "Real", 4), Variable("debug", "output", "Real", 5),
        Variable("state", "local", "Real", 6)]
MEAS = ["x", "v", "z_head", "vz_frame"]


def test_inputs_by_name_and_by_mapping_outputs_in_control_order():
    b = bind("c.fmu", VARS, MEAS, ["force"], {"speed": "v"}, {})
    assert b.input_vrs == (2, 3) and b.input_index == (2, 1) and b.output_vrs == (4,)
    b = bind("c.fmu", VARS, MEAS, ["force"], {"speed": "v"}, {"debug": "force"})
    assert b.output_vrs == (5,)


def test_an_unmatched_input_names_itself_and_what_the_plant_measures():
    with pytest.raises(BindingError, match=r"input 'speed' matches no measurement.*the plant measures: x, v"):
        bind("c.fmu", VARS, MEAS, ["force"], {}, {})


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


def test_start_values_go_to_parameters_of_that_name_and_type():
    starts = starts_for("c.fmu", VARS, {"kp": 1500.0, "n": 3})
    assert [(s.var.name, s.value) for s in starts] == [("kp", 1500.0), ("n", 3)]
    with pytest.raises(BindingError, match="no parameter 'kd' to set; its parameters: kp, n"):
        starts_for("c.fmu", VARS, {"kd": 1.0})
    with pytest.raises(BindingError, match="no parameter 'z_head'"):  # an input is no parameter
        starts_for("c.fmu", VARS, {"z_head": 1.0})
    with pytest.raises(BindingError, match=r"'n' \(Integer\) cannot take 2.5"):
        starts_for("c.fmu", VARS, {"n": 2.5})


def test_split_params_takes_the_mappings_out():
    assert split_params({"inputs": {"a": "x"}, "kp": 1.0}) == ({"a": "x"}, {}, {"kp": 1.0})
    with pytest.raises(BindingError, match="inputs must be a table"):
        split_params({"inputs": ["a"]})


def test_the_communication_step_must_be_a_whole_number_of_fixed_internal_steps():
    check_step("c.fmu", 0.001, None)
    check_step("c.fmu", 0.001, 0.001)
    check_step("c.fmu", 0.001, 0.00025)
    with pytest.raises(BindingError, match=r"steps internally at 0.0004 s and cannot advance by the plant's "
                                           r"dt = 0.001 s.*set run.dt to a multiple of 0.0004 s"):
        check_step("c.fmu", 0.001, 0.0004)
    with pytest.raises(BindingError, match="steps internally at 0.002 s"):
        check_step("c.fmu", 0.001, 0.002)
