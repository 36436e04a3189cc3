# Held-out test world (paper Fig. 15, environment 2 in spirit): a zig-zag room below, a doorway, and an
# open plaza with pillars, a table, a chair and a place to talk above.  Units: metres, degrees.
name: env2
bounds: [0.0, 0.0, 24.0, 24.0]
walls:
  - {polyline: [[0.0, 0.0], [24.0, 0.0], [24.0, 24.0], [0.0, 24.0]], closed: true}
  # plaza | room partition with a 2 m doorway at x = 10..12
  - [0.0, 12.0, 10.0, 12.0]
  - [12.0, 12.0, 24.0, 12.0]
  # zig-zag inner walls of the room
  - [8.0, 4.0, 8.0, 12.0]
  - [16.0, 0.0, 16.0, 8.0]
discs:
  - {x: 3.0, y: 15.0, r: 0.3, height: 3.0}
  - {x: 17.0, y: 17.0, r: 0.35, height: 3.0}
  - {x: 20.0, y: 19.5, r: 0.35, height: 3.0}
  - {x: 7.5, y: 22.3, r: 0.5, height: 0.75}  # a round table
  - {x: 4.0, y: 6.0, r: 0.25, height: 1.0}
routes:
  main: [[2.0, 9.0], [2.5, 2.0], [12.0, 2.0], [12.0, 10.0], [11.0, 11.0], [11.0, 16.0], [6.0, 20.0],
         [2.0, 22.0]]
  east: [[12.0, 6.0], [14.0, 10.0], [20.0, 10.0], [21.0, 3.0]]
  plaza: [[13.0, 14.0], [21.5, 14.0], [22.0, 22.0], [13.0, 22.0], [13.0, 15.0]]
  west: [[6.0, 1.5], [6.0, 10.0], [1.5, 10.5]]
chairs:
  - {x: 9.2, y: 15.0, yaw_deg: 45.0, route: main, access: 5}
  - {x: 14.5, y: 20.5, yaw_deg: -90.0, route: plaza, access: 3}
talk_spots:
  - {x: 4.0, y: 18.5, route: main, access: 6}
  - {x: 18.5, y: 15.8, route: plaza, access: 1}
crowd_areas:
  - [13.0, 13.0, 23.0, 23.0]
  - [1.0, 5.0, 7.0, 11.0]
  - [17.0, 1.0, 23.0, 7.0]
designated_route: main
combined: {route: main, stand_at: 2, chair: 0, talk_spot: 0}
