"""Parameters of planning a mission on the wall: speeds, the wall's map, its frame."""

from __future__ import annotations

from common.params import param, register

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
    param("wall_x_min_m", 0.0, "m", -1e4, 1e4, "mavlink", "Wall bounds: left edge (wall X)."),
    param("wall_x_max_m", 10.0, "m", -1e4, 1e4, "mavlink", "Wall bounds: right edge (wall X)."),
    param("wall_y_min_m", 0.0, "m", -1e4, 1e4, "mavlink", "Wall bounds: bottom edge (wall Y)."),
    param("wall_y_max_m", 10.0, "m", -1e4, 1e4, "mavlink", "Wall bounds: top edge (wall Y)."),
    param("wall_margin_m", 0.2, "m", 0.0, 10.0, "mavlink",
       "Mission positions (and circle extents) must stay this far inside the wall bounds "
       "(about half the robot's size)."),
    param("origin_lat_deg", 47.397742, "deg", -90.0, 90.0, "mavlink",
       "Latitude that wall point (0, 0) is drawn at on a ground station's map. The wall X axis "
       "maps to east and Y (up) to north. Over MAVLink it travels as float32 (~0.5 m)."),
    param("origin_lon_deg", 8.545594, "deg", -180.0, 180.0, "mavlink", "Longitude of wall point (0, 0)."),
))
