"""The user's own building as a deconav scenario: an IFC storey (IfcOpenShell) or a DXF plan
(ezdxf) cut into plan polygons (shapely), rasterised into a ROS map_server map and written with a
scenario whose rooms are named places (``deconav import-map``, docs/buildings.md).

Needs the optional extra ``pip install 'deconav[buildings]'``. The package writes files that
:mod:`deconav.envs.scenario` reads and imports nothing above :mod:`deconav.sim`.
"""
