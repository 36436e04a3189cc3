# Second held-out world (docs/MODEL.md "Evaluation protocol", generalisation): never used for training or
# tuning.  A hall with pillars (west), a 2.4 m corridor running east from it with a T-junction whose 2.4 m
# branch leads north into a small room, and a south room split by a partition into two bays, reached from
# the hall and from the corridor through 1.4 m doorways.  The block between the corridor, the branch and the
# hall (x 8..13, y 9.2..16) is solid.  Units: metres, degrees.
#
#   y=16 +--------+------+--+---------+
#        |  hall  |solid |br| room NE |     br = branch (x 13..15.4), the T's stem
#        |  o     |block |  |  o      |
#   9.2  |        +------+  +---------+
#        |        corridor (y 6.8..9.2)|     the corridor's mouth opens into the hall at x = 8
#   6.8  |  o     +----------+ +------+     south doorway x 17..18.4
#        |        |          |   o    |
#   2..3.4 doorway   south   |partition (x = 14, y 0..4.5)
#   y=0  +--------+----------+--------+  x = 22
name: env3
bounds: [0.0, 0.0, 22.0, 16.0]
walls:
  - {polyline: [[0.0, 0.0], [22.0, 0.0], [22.0, 16.0], [0.0, 16.0]], closed: true}
  # hall | south room, with a 1.4 m doorway at y = 2.0..3.4; then the corridor's south wall to its doorway
  - [8.0, 0.0, 8.0, 2.0]
  - {polyline: [[8.0, 3.4], [8.0, 6.8], [17.0, 6.8]]}
  - [18.4, 6.8, 22.0, 6.8]
  # the solid block: hall wall, corridor north wall west of the T, the branch's west wall
  - {polyline: [[8.0, 16.0], [8.0, 9.2], [13.0, 9.2], [13.0, 16.0]]}
  # corridor north wall east of the T (room NE's south wall) and the branch's east wall up to the room
  - {polyline: [[22.0, 9.2], [15.4, 9.2], [15.4, 13.0]]}
  # the partition between the south room's two bays
  - [14.0, 0.0, 14.0, 4.5]
discs:
  - {x: 5.2, y: 4.8, r: 0.3, height: 3.0}
  - {x: 2.5, y: 8.0, r: 0.3, height: 3.0}
  - {x: 5.0, y: 11.5, r: 0.3, height: 3.0}
  - {x: 2.5, y: 14.0, r: 0.3, height: 3.0}
  - {x: 16.2, y: 3.2, r: 0.3, height: 3.0}
  - {x: 18.0, y: 11.5, r: 0.35, height: 0.75}  # a round table in room NE
routes:
  # south room -> hall doorway -> round a pillar -> corridor -> T-junction -> branch -> room NE (38.3 m)
  main: [[13.0, 5.4], [10.0, 2.7], [6.5, 2.7], [3.5, 5.0], [4.5, 8.0], [14.2, 8.0], [14.2, 14.0], [19.0, 14.0],
         [20.0, 10.8]]
  corridor: [[4.0, 8.0], [21.0, 8.0]]
  link: [[17.7, 1.5], [17.7, 8.0], [14.2, 8.0], [14.2, 13.5], [16.5, 14.8]]
  hall_loop: [[1.2, 1.5], [6.8, 1.5], [6.8, 15.0], [1.2, 15.0], [1.2, 2.0]]
  ne_loop: [[16.5, 14.8], [21.0, 14.8], [21.0, 10.3], [16.5, 10.3], [16.5, 14.0]]
  south: [[9.5, 5.6], [20.8, 5.6], [20.8, 1.2], [15.2, 1.2]]
chairs:
  - {x: 2.6, y: 10.2, yaw_deg: 0.0, route: main, access: 4}
  - {x: 19.6, y: 15.2, yaw_deg: -90.0, route: ne_loop, access: 1}
  - {x: 19.0, y: 3.2, yaw_deg: 90.0, route: south, access: 1}
talk_spots:
  - {x: 20.6, y: 12.2, route: main, access: 7}
  - {x: 4.0, y: 14.0, route: hall_loop, access: 2}
crowd_areas:
  - [0.6, 0.6, 4.4, 6.0]
  - [0.6, 11.0, 7.4, 15.4]
  - [16.0, 9.8, 21.4, 15.4]
  - [14.6, 0.6, 21.4, 5.0]
designated_route: main
combined: {route: main, stand_at: 3, chair: 0, talk_spot: 0}
