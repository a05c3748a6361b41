"""quav_wire.geodesy: the one NED <-> lat/lon map, held to spherical trigonometry computed here
(haversine distance, initial bearing, destination point) and to the plant and vehicle that use it."""
import math

import pytest

from quav_autopilot.link.gcs import ned_to_lla
from quav_sitl_plant.sensors import SensorSuite, sensor_config
from quav_wire import geodesy
from quav_wire.geodesy import EARTH_RADIUS_M, MapProjection

R = 6371000.0          # m: the sphere, as PX4's CONSTANTS_RADIUS_OF_EARTH
MM = 1e-3
REFERENCES = [(47.397742, 8.545594),     # PX4's default home (ours)
              (0.0, 0.0), (-33.8688, 151.2093), (78.2232, 15.6267), (-54.8, -68.3), (10.0, 179.999)]
DISTANCES = [0.01, 1.0, 100.0, 1000.0, 10000.0]
BEARINGS = [0.0, 30.0, 90.0, 135.0, 180.0, 250.0, 315.0]


def haversine(lat1, lon1, lat2, lon2) -> float:
    """Great-circle distance [m] on the R sphere."""
    p1, p2, dp, dl = map(math.radians, (lat1, lat2, lat2 - lat1, lon2 - lon1))
    h = math.sin(dp / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(dl / 2) ** 2
    return 2 * R * math.asin(math.sqrt(h))


def bearing(lat1, lon1, lat2, lon2) -> float:
    """Initial bearing [rad] from point 1 to point 2."""
    p1, p2, dl = math.radians(lat1), math.radians(lat2), math.radians(lon2 - lon1)
    return math.atan2(math.sin(dl) * math.cos(p2),
                      math.cos(p1) * math.sin(p2) - math.sin(p1) * math.cos(p2) * math.cos(dl))


def destination(lat, lon, dist, brg_deg) -> tuple[float, float]:
    """The point `dist` [m] from (lat, lon) at initial bearing brg_deg, longitude in [-180, 180]."""
    p1, l1, d, b = math.radians(lat), math.radians(lon), dist / R, math.radians(brg_deg)
    p2 = math.asin(math.sin(p1) * math.cos(d) + math.cos(p1) * math.sin(d) * math.cos(b))
    l2 = l1 + math.atan2(math.sin(b) * math.sin(d) * math.cos(p1), math.cos(d) - math.sin(p1) * math.sin(p2))
    return math.degrees(p2), (math.degrees(l2) + 180.0) % 360.0 - 180.0


def test_the_radius_is_px4s():
    assert EARTH_RADIUS_M == R


@pytest.mark.parametrize("ref", REFERENCES)
def test_ned_to_lat_lon_keeps_distance_and_bearing_to_a_millimetre_out_to_10_km(ref):
    proj = MapProjection(*ref)
    for dist in DISTANCES:
        for b in BEARINGS:
            n, e = dist * math.cos(math.radians(b)), dist * math.sin(math.radians(b))
            lat, lon = proj.reproject(n, e)
            assert -180.0 <= lon <= 180.0
            assert abs(haversine(*ref, lat, lon) - dist) < MM, (ref, dist, b)
            assert haversine(lat, lon, *destination(*ref, dist, b)) < MM, (ref, dist, b)
            if dist >= 1.0:         # a bearing's arc at the point: dist * angle
                err = math.remainder(bearing(*ref, lat, lon) - math.radians(b), math.tau)
                assert abs(err) * dist < MM, (ref, dist, b)
            assert math.dist(proj.project(lat, lon), (n, e)) < MM, (ref, dist, b)    # round trip


@pytest.mark.parametrize("ref", REFERENCES)
def test_lat_lon_to_ned_is_the_distance_along_the_bearing_to_a_millimetre_out_to_10_km(ref):
    proj = MapProjection(*ref)
    for dist in DISTANCES:
        for b in BEARINGS:
            lat, lon = destination(*ref, dist, b)
            n, e = proj.project(lat, lon)
            assert math.dist((n, e), (dist * math.cos(math.radians(b)), dist * math.sin(math.radians(b)))) < MM
            assert haversine(*proj.reproject(n, e), lat, lon) < MM, (ref, dist, b)     # round trip


def test_the_functions_are_the_projection_about_home():
    home = (47.397742, 8.545594, 488.0)
    lat, lon = geodesy.global_from_ned(700.0, -300.0, home)
    assert (lat, lon) == MapProjection(*home[:2]).reproject(700.0, -300.0)
    assert geodesy.ned_from_global(lat, lon, home[:2]) == pytest.approx((700.0, -300.0), abs=1e-6)
    assert geodesy.global_from_ned(0.0, 0.0, home) == home[:2]


def test_across_the_antimeridian_longitudes_wrap():
    proj = MapProjection(10.0, 179.9995)
    lat, lon = proj.reproject(0.0, 1000.0)
    assert -180.0 < lon < -179.99
    assert proj.project(lat, lon) == pytest.approx((0.0, 1000.0), abs=MM)


@pytest.mark.parametrize("ref", [(91.0, 0.0), (0.0, 180.5), (math.nan, 0.0), (0.0, math.inf)])
def test_a_reference_off_the_globe_is_refused(ref):
    with pytest.raises(ValueError, match="out of range"):
        MapProjection(*ref)


@pytest.mark.parametrize("ref", [None, (1.0,), (1.0, 2.0, 3.0, 4.0)])
def test_a_missing_or_malformed_home_is_refused_naming_home(ref):
    with pytest.raises(ValueError, match="home"):
        geodesy.ned_from_global(47.0, 8.0, ref)


def test_the_degE7_encoding_rounds_and_clamps():
    assert geodesy.lat_e7(47.39774256) == 473977426          # x 1e7 = ...25.6: rounded up
    assert geodesy.lat_e7(47.39774254) == 473977425
    assert geodesy.lon_e7(-8.54559456) == -85455946          # truncation would give -...945
    assert geodesy.lon_e7(-8.54559454) == -85455945
    assert geodesy.lat_e7(90.5) == 900000000 and geodesy.lat_e7(-95.0) == -900000000
    assert geodesy.lon_e7(181.0) == 1800000000 and geodesy.lon_e7(-1e300) == -1800000000
    assert geodesy.lat_e7(math.nan) == 0 == geodesy.lon_e7(math.nan)
    proj = MapProjection(47.397742, 8.545594)
    lat, lon = proj.reproject(123.456, -78.9)
    assert proj.reproject_e7(123.456, -78.9) == (round(lat * 1e7), round(lon * 1e7))


def test_altitudes_amsl_and_down():
    assert geodesy.alt_amsl(488.0, -2.5) == 490.5
    assert geodesy.down_from_amsl(488.0, 490.5) == -2.5
    assert geodesy.alt_mm(490.5004) == 490500 and geodesy.alt_mm(490.5006) == 490501
    assert geodesy.alt_mm(-0.0016) == -2
    assert geodesy.alt_mm(1e12) == 2**31 - 1 and geodesy.alt_mm(math.nan) == 0


@pytest.mark.parametrize("brg", range(0, 360, 45))
def test_1_km_from_home_the_plants_gps_and_the_vehicles_telemetry_agree_to_the_unit(brg):
    """The same truth point 1 km from home: the plant's HIL_GPS lat/lon (SensorSuite, no noise) and the
    vehicle's GLOBAL_POSITION_INT / GPS_RAW_INT lat/lon (gcs.ned_to_lla, rounded as they are) within one
    unit of degE7 per axis, and both at the spherical destination point."""
    home = (47.397742, 8.545594, 488.0)
    sensors = SensorSuite(sensor_config({"home": {"lat_deg": home[0], "lon_deg": home[1], "alt_m": home[2]}}))
    n, e, d = 1000.0 * math.cos(math.radians(brg)), 1000.0 * math.sin(math.radians(brg)), -3.0
    plant_lat, plant_lon, plant_alt = sensors.geodetic_e7(n, e, d)
    lat, lon, alt = ned_to_lla(home, (0.0, 0.0, 0.0), (n, e, d))
    vehicle = (round(lat * 1e7), round(lon * 1e7))
    assert abs(plant_lat - vehicle[0]) <= 1 and abs(plant_lon - vehicle[1]) <= 1, (plant_lat, plant_lon, vehicle)
    assert plant_alt == round(alt * 1000) == 491000
    truth = destination(home[0], home[1], 1000.0, brg)
    assert abs(plant_lat - truth[0] * 1e7) <= 1 and abs(plant_lon - truth[1] * 1e7) <= 1, (plant_lat, plant_lon, truth)
    # and home, as HOME_POSITION / GPS_GLOBAL_ORIGIN report it, is the reference itself
    assert ned_to_lla(home, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)) == home
