"""The vehicle loader: a valid file round-trips, and every kind of bad file is named."""

from __future__ import annotations

import os
import stat

import numpy as np
import pytest

import ornithopter as orn
from ornithopter.errors import VehicleError
from ornithopter.vehicle import load_vehicle, vehicle_from_dict

from .helpers import dumps, minimal_doc, write


def test_minimal_file_loads(tmp_path):
    path = write(tmp_path, minimal_doc())
    veh = load_vehicle(path)
    assert veh.name == "tiny" and veh.source == str(path) and veh.schema_version == 1
    assert [b.name for b in veh.bodies] == ["fuselage", "wing", "link", "tail"]
    assert [b.parent for b in veh.bodies] == [-1, 0, 0, 2]
    assert veh.bodies[0].joint is None
    tail = veh.bodies[3]
    assert tail.joint.stiffness == 0.1 and tail.joint.damping == 0.01
    assert tail.joint.role == "tail_pitch" and veh.joint_index("tail_pitch") == 2
    np.testing.assert_array_equal(veh.bodies[1].joint.axis, [-1, 0, 0])
    np.testing.assert_array_equal(veh.bodies[1].joint.rotation, np.eye(3))
    assert veh.bodies[1].joint.limits == (-1.0, 1.0)
    assert veh.stroke.frequency == 5.0 and veh.stroke.mean == 0.1
    assert veh.reference["area"] == 0.1
    np.testing.assert_allclose(veh.total_mass, 0.23)
    # read-only data
    with pytest.raises(ValueError):
        veh.bodies[0].inertia[0, 0] = 1.0
    with pytest.raises(TypeError):
        veh.reference["area"] = 2.0


def test_str_and_path_accepted_and_file_untouched(tmp_path):
    path = write(tmp_path, minimal_doc())
    before = (path.read_bytes(), os.stat(path).st_mtime_ns)
    path.chmod(stat.S_IRUSR)  # read-only is enough
    try:
        assert load_vehicle(str(path)).name == load_vehicle(path).name
    finally:
        path.chmod(stat.S_IRUSR | stat.S_IWUSR)
    assert (path.read_bytes(), os.stat(path).st_mtime_ns) == before


def test_default_vehicle_is_embedded():
    veh = orn.load_vehicle()
    assert veh.source == "<embedded slowhawk2>"
    assert veh.bodies[0].name == "fuselage"
    for role in ("wing_right", "wing_left", "tail_roll", "tail_pitch"):
        veh.joint_index(role)


def test_non_unit_axis_is_normalised_and_rotation_projected():
    doc = minimal_doc()
    doc["bodies"][1]["joint"]["axis"] = [-2.0, 0.0, 0.0]
    c = 0.7071  # typed cosine of 45 deg: orthonormal only to ~1e-5 -> rejected
    doc["bodies"][1]["joint"]["rotation"] = [[1, 0, 0], [0, c, -c], [0, c, c]]
    with pytest.raises(VehicleError, match=r"bodies\[1\]\.joint\.rotation"):
        vehicle_from_dict(doc)
    c = 0.70710678  # orthonormal to ~1e-8: accepted and projected onto SO(3)
    doc["bodies"][1]["joint"]["rotation"] = [[1, 0, 0], [0, c, -c], [0, c, c]]
    veh = vehicle_from_dict(doc)
    j = veh.bodies[1].joint
    np.testing.assert_array_equal(j.axis, [-1.0, 0.0, 0.0])
    np.testing.assert_allclose(j.rotation.T @ j.rotation, np.eye(3), atol=1e-15)
    np.testing.assert_allclose(j.rotation[1, 1], np.sqrt(0.5), atol=1e-8)


def test_dict_input_not_mutated():
    doc = minimal_doc()
    keep = minimal_doc()
    vehicle_from_dict(doc)
    assert doc == keep


def test_attachments_generic_part():
    doc = minimal_doc()
    doc["surfaces"] = [{"name": "w", "kind": "strip_wing", "body": "wing",
                        "root": [0.0, 0.01, 0.0], "chord_root": 0.2,
                        "table": {"cl": [1.0, 2.0]}}]
    doc["actuators"] = [{"name": "drive", "kind": "flapping_drive", "gain": 6.0}]
    doc["sensors"] = [{"name": "imu", "kind": "imu", "rate": 200}]
    veh = vehicle_from_dict(doc)
    s = veh.surfaces[0]
    assert (s.name, s.kind, s.body) == ("w", "strip_wing", 1)
    assert s.params["root"] == (0.0, 0.01, 0.0) and s.params["chord_root"] == 0.2
    assert set(s.params) == {"root", "chord_root", "table"}
    with pytest.raises(TypeError):
        s.params["table"]["cl"] = 0  # nested tables are read-only too
    assert veh.actuators[0].params == {"gain": 6.0}
    assert veh.sensors[0].kind == "imu" and veh.sensors[0].params["rate"] == 200


def _set(path, value):
    def mutate(doc):
        target = doc
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value
    return mutate


def _del(path):
    def mutate(doc):
        target = doc
        for key in path[:-1]:
            target = target[key]
        del target[path[-1]]
    return mutate


I3 = [[1e-4, 0, 0], [0, 1e-4, 0], [0, 0, 1e-4]]
BAD = {
    # missing / unknown keys
    "missing top key": (_del(["stroke"]), "stroke", "missing"),
    "missing body key": (_del(["bodies", 1, "mass"]), "bodies[1].mass", "missing"),
    "missing joint": (_del(["bodies", 1, "joint"]), "bodies[1].joint", "missing"),
    "missing joint axis": (_del(["bodies", 1, "joint", "axis"]), "bodies[1].joint.axis",
                           "missing"),
    "missing parent": (_del(["bodies", 2, "parent"]), "bodies[2].parent", "missing"),
    "unknown top key": (_set(["colour"], "red"), "colour", "unknown key"),
    "unknown body key": (_set(["bodies", 2, "masss"], 1.0), "bodies[2].masss", "unknown key"),
    "unknown joint key": (_set(["bodies", 1, "joint", "axes"], [1, 0, 0]),
                          "bodies[1].joint.axes", "unknown key"),
    "unknown stroke key": (_set(["stroke", "freq"], 3.0), "stroke.freq", "unknown key"),
    "unknown reference key": (_set(["reference", "aera"], 3.0), "reference.aera", "unknown"),
    # masses
    "zero mass leaf": (_set(["bodies", 3, "mass"], 0.0), "bodies[3].mass", "mass 0"),
    "negative mass": (_set(["bodies", 1, "mass"], -0.1), "bodies[1].mass", ">= 0"),
    "massless with inertia": (_set(["bodies", 2, "inertia"], I3), "bodies[2].inertia",
                              "massless"),
    # inertia
    "asymmetric inertia": (_set(["bodies", 1, "inertia"],
                                [[2e-4, 1e-5, 0], [0, 1e-4, 0], [0, 0, 3e-4]]),
                           "bodies[1].inertia", "not symmetric"),
    "indefinite inertia": (_set(["bodies", 1, "inertia"],
                                [[2e-4, 0, 0], [0, -1e-4, 0], [0, 0, 3e-4]]),
                           "bodies[1].inertia", "positive definite"),
    "zero inertia with mass": (_set(["bodies", 1, "inertia"], [[0] * 3] * 3),
                               "bodies[1].inertia", "positive definite"),
    "triangle inequality": (_set(["bodies", 2 + 1, "inertia"],
                                 [[1e-5, 0, 0], [0, 1e-5, 0], [0, 0, 3e-5]]),
                            "bodies[3].inertia", "triangle"),
    # triangle inequality on the principal moments of a rotated (non-diagonal) tensor
    "triangle rotated": (_set(["bodies", 1, "inertia"],
                              [[2e-5, 1e-5, 0], [1e-5, 2e-5, 0], [0, 0, 5e-5]]),
                         "bodies[1].inertia", "triangle"),
    "inertia shape": (_set(["bodies", 1, "inertia"], [[1, 0, 0], [0, 1, 0]]),
                      "bodies[1].inertia", "shape"),
    # joints
    "zero axis": (_set(["bodies", 1, "joint", "axis"], [0.0, 0.0, 0.0]),
                  "bodies[1].joint.axis", "zero joint axis"),
    "axis shape": (_set(["bodies", 1, "joint", "axis"], [1.0, 0.0]), "bodies[1].joint.axis",
                   "shape"),
    "rotation not orthonormal": (_set(["bodies", 1, "joint", "rotation"],
                                      [[1, 0, 0], [0, 1, 0.1], [0, 0, 1]]),
                                 "bodies[1].joint.rotation", "orthonormal"),
    "rotation reflection": (_set(["bodies", 1, "joint", "rotation"],
                                 [[1, 0, 0], [0, 1, 0], [0, 0, -1]]),
                            "bodies[1].joint.rotation", "det"),
    "unknown role": (_set(["bodies", 1, "joint", "role"], "wing_middle"),
                     "bodies[1].joint.role", "unknown joint role"),
    "duplicate role": (_set(["bodies", 3, "joint", "role"], "tail_roll"),
                       "bodies[3].joint.role", "already used"),
    "limits reversed": (_set(["bodies", 1, "joint", "limits"], [1.0, -1.0]),
                        "bodies[1].joint.limits", "lower"),
    "negative stiffness": (_set(["bodies", 3, "joint", "stiffness"], -1.0),
                           "bodies[3].joint.stiffness", ">= 0"),
    "root with joint": (_set(["bodies", 0, "joint"], {"axis": [1, 0, 0], "origin": [0, 0, 0]}),
                        "bodies[0].joint", "root"),
    "root with parent": (_set(["bodies", 0, "parent"], "wing"), "bodies[0].parent", "root"),
    # tree
    "unknown parent": (_set(["bodies", 3, "parent"], "lnk"), "bodies[3].parent",
                       "unknown parent"),
    "self parent": (_set(["bodies", 3, "parent"], "tail"), "bodies[3].parent", "cycle"),
    "parent after child": (_set(["bodies", 2, "parent"], "tail"), "bodies[2].parent",
                           "cycle|after"),
    "duplicate name": (_set(["bodies", 3, "name"], "wing"), "bodies[3].name", "duplicate"),
    # types
    "mass is a string": (_set(["bodies", 1, "mass"], "0.02"), "bodies[1].mass", "number"),
    "mass is a bool": (_set(["bodies", 1, "mass"], True), "bodies[1].mass", "number"),
    "com element string": (_set(["bodies", 1, "com"], [0.0, "a", 0.0]), "bodies[1].com",
                           "number"),
    "name not a string": (_set(["bodies", 1, "name"], 3), "bodies[1].name", "string"),
    "bodies not array": (_set(["bodies"], 3), "bodies", "array of tables"),
    "empty bodies": (_set(["bodies"], []), "bodies", "at least one"),
    "joint not a table": (_set(["bodies", 1, "joint"], 3), "bodies[1].joint", "table"),
    "infinite mass": (_set(["bodies", 1, "mass"], float("inf")), "bodies[1].mass", "finite"),
    # schema and stroke
    "schema version": (_set(["schema_version"], 2), "schema_version", "unsupported"),
    "schema version type": (_set(["schema_version"], "1"), "schema_version", "integer"),
    "zero frequency": (_set(["stroke", "frequency"], 0.0), "stroke.frequency", "> 0"),
    "negative frequency": (_set(["stroke", "frequency"], -4.0), "stroke.frequency", "> 0"),
    "negative amplitude": (_set(["stroke", "amplitude"], -0.1), "stroke.amplitude", ">= 0"),
    "harmonic shape": (_set(["stroke", "harmonics"], [[0.1, 0.2, 0.3]]),
                       "stroke.harmonics[0]", "shape"),
    "reference area": (_set(["reference", "area"], 0.0), "reference.area", "> 0"),
    "reference rates": (_set(["reference", "rates"], "radians"), "reference.rates", "one of"),
    # attachments
    "surface unknown body": (_set(["surfaces"], [{"name": "s", "kind": "k", "body": "wung"}]),
                             "surfaces[0].body", "unknown body"),
    "surface without body": (_set(["surfaces"], [{"name": "s", "kind": "k"}]),
                             "surfaces[0].body", "missing"),
    "sensor kind type": (_set(["sensors"], [{"name": "s", "kind": 3}]), "sensors[0].kind",
                         "string"),
    "actuator duplicate": (_set(["actuators"], [{"name": "a", "kind": "k"},
                                                {"name": "a", "kind": "k"}]),
                           "actuators[1].name", "duplicate"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_file_names_file_and_field(tmp_path, case):
    mutate, field, message = BAD[case]
    doc = minimal_doc()
    mutate(doc)
    path = write(tmp_path, doc)
    with pytest.raises(VehicleError, match=message) as info:
        load_vehicle(path)
    err = info.value
    assert err.field == field, str(err)
    assert err.file == str(path)
    assert str(path) in str(err) and field in str(err)


def test_cycle_is_reported_as_cycle():
    doc = minimal_doc()
    doc["bodies"][2]["parent"] = "tail"  # link <- tail <- link
    with pytest.raises(VehicleError, match="cycle in the body tree: link -> tail -> link"):
        vehicle_from_dict(doc)
    doc = minimal_doc()
    doc["bodies"].append({"name": "late", "parent": "fuselage", "mass": 0.01, "com": [0, 0, 0],
                          "inertia": I3, "joint": {"axis": [0, 0, 1], "origin": [0, 0, 0]}})
    doc["bodies"][1]["parent"] = "late"  # late comes after wing, no cycle
    with pytest.raises(VehicleError, match="comes after its child"):
        vehicle_from_dict(doc)


def test_flat_plate_inertia_is_allowed():
    # a thin plate sits exactly on the triangle inequality: Izz = Ixx + Iyy
    doc = minimal_doc()
    doc["bodies"][3]["inertia"] = [[1e-5, 0, 0], [0, 2e-5, 0], [0, 0, 3e-5]]
    vehicle_from_dict(doc)


def test_missing_file(tmp_path):
    path = tmp_path / "nope.toml"
    with pytest.raises(VehicleError, match="not found") as info:
        load_vehicle(path)
    assert info.value.file == str(path)


def test_directory_and_bad_encoding(tmp_path):
    with pytest.raises(VehicleError, match="directory"):
        load_vehicle(tmp_path)
    path = tmp_path / "latin1.toml"
    path.write_bytes(b'name = "\xe9"\n')
    with pytest.raises(VehicleError, match="UTF-8"):
        load_vehicle(path)


def test_corrupt_toml(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(dumps(minimal_doc())[:-40] + "\n[[bodies]\nname = ", encoding="utf-8")
    with pytest.raises(VehicleError, match="not valid TOML") as info:
        load_vehicle(path)
    assert str(path) in str(info.value)


def test_bad_path_type():
    with pytest.raises(VehicleError, match="path"):
        load_vehicle(3)


def test_unknown_option_raises():
    with pytest.raises(TypeError):
        load_vehicle(None, strict=True)
