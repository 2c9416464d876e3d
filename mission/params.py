"""Parameters of planning a mission on the wall: speeds, the wall's map, its frame."""

from __future__ import annotations

from common.params import param, register

_LIMIT = "a mission sanity limit: the link's missions are checked against it"

MISSION_SPECS = register((
    # --- MAVLink vehicle endpoint (companion/mavlink/) ----------------------------------
    param("mav_local_scale", "spec", "-", None, None, "mavlink",
       "Scaling of x, y of MISSION_ITEM_INT in local frames: 'spec' metres x 1e4 (MAVLink "
       "spec, pymavlink, MAVSDK MissionRaw), 'e7' metres x 1e7 (what MAVProxy and QGC send).",
       ("spec", "e7")),
    param("mis_speed_mps", 0.05, "m/s", 0.005, 1.0, "mavlink",
       "Mission speed until a DO_CHANGE_SPEED. Chosen: between the paper's 0.04 and 0.06 m/s."),
    param("mis_pivot_dps", 20.0, "deg/s", 1.0, 180.0, "mavlink", "Turn rate of the pivots at mission corners."),
    param("mis_corner_deg", 2.0, "deg", 0.0, 90.0, "mavlink",
       "Heading changes below this at a corner are driven without a pivot."),
    param("mis_accept_radius_m", 0.01, "m", 0.001, 1.0, "mavlink",
       "A waypoint closer than this to where its leg starts counts as reached: no leg and no "
       "pivot onto a bearing the position noise sets. Chosen: the 1 cm tracking band; at a "
       "mission's start the estimate is 3-5 mm off the truth, and paper_straight.plan's first "
       "waypoint, 2.9 mm from its start, pivoted the robot 0-112 deg by chance before.", mav_id="MIS_ACCEPT_RAD"),
    param("wall_x_min_m", 0.0, "m", -1e4, 1e4, "mavlink", "Wall bounds: left edge (wall X)."),
    param("wall_x_max_m", 10.0, "m", -1e4, 1e4, "mavlink", "Wall bounds: right edge (wall X)."),
    param("wall_y_min_m", 0.0, "m", -1e4, 1e4, "mavlink", "Wall bounds: bottom edge (wall Y)."),
    param("wall_y_max_m", 10.0, "m", -1e4, 1e4, "mavlink", "Wall bounds: top edge (wall Y)."),
    param("wall_margin_m", 0.2, "m", 0.0, 10.0, "mavlink",
       "Mission positions (and circle extents) must stay this far inside the wall bounds "
       "(about half the robot's size)."),
    # --- mission sanity limits (mission/items.py check_item, check_mission) ---------------
    param("mis_max_duration_s", 36000.0, "s", 60.0, 604800.0, "mavlink",
       "Longest mission accepted: its reference, driven from its first item, must end within "
       "this. Chosen: 10 h, longer than any mission on a 10 m wall at the lowest speed; 1e30 s "
       "loiters were accepted and flown before.", config_only=_LIMIT),
    param("mis_max_turns", 100.0, "-", 1.0, 10000.0, "mavlink",
       "Most turns of one NAV_LOITER_TURNS. Chosen: 100 turns of a 0.5 m circle take 1.7 h at "
       "the default speed; 1e9 turns were accepted and flown before.", config_only=_LIMIT),
    param("mis_max_delay_s", 3600.0, "s", 1.0, 86400.0, "mavlink",
       "Longest time of one hold, NAV_LOITER_TIME, NAV_DELAY or CONDITION_DELAY. Chosen: 1 h.",
       config_only=_LIMIT),
    param("mis_speed_min_mps", 0.005, "m/s", 0.001, 0.1, "mavlink",
       "Slowest DO_CHANGE_SPEED accepted (the fastest is v_max_mps). Chosen: the lower bound "
       "of mis_speed_mps; a 1e-30 m/s speed was accepted before and never ended.",
       config_only=_LIMIT),
    param("origin_lat_deg", 47.397742, "deg", -90.0, 90.0, "mavlink",
       "Latitude that wall point (0, 0) is drawn at on a ground station's map. The wall X axis "
       "maps to east and Y (up) to north. Over MAVLink it travels as float32 (~0.5 m)."),
    param("origin_lon_deg", 8.545594, "deg", -180.0, 180.0, "mavlink", "Longitude of wall point (0, 0)."),
))
