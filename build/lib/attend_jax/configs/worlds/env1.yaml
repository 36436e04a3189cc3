# Training world (paper Fig. 15, environment 1 in spirit): an open hall with pillars, a doorway, a 3 m
# corridor and a right-angle turn into a second corridor.  Units: metres, degrees.
name: env1
bounds: [0.0, 0.0, 30.0, 20.0]
walls:
  - {polyline: [[0.0, 0.0], [30.0, 0.0], [30.0, 20.0], [0.0, 20.0]], closed: true}
  # hall | corridor partition with a 2 m doorway at y = 9..11
  - [14.0, 0.0, 14.0, 9.0]
  - [14.0, 11.0, 14.0, 20.0]
  # east corridor (y = 8.5..11.5), turning north between x = 24.5 and 27.5
  - {polyline: [[14.0, 8.5], [27.5, 8.5], [27.5, 20.0]]}
  - {polyline: [[14.0, 11.5], [24.5, 11.5], [24.5, 20.0]]}
discs:
  - {x: 4.0, y: 5.0, r: 0.3, height: 3.0}
  - {x: 9.0, y: 5.0, r: 0.3, height: 3.0}
  - {x: 4.0, y: 15.0, r: 0.3, height: 3.0}
  - {x: 9.0, y: 15.0, r: 0.3, height: 3.0}
  - {x: 20.0, y: 11.1, r: 0.2, height: 1.0}  # a bin against the corridor wall
routes:
  main: [[2.0, 3.0], [5.0, 3.0], [8.0, 3.0], [12.0, 6.0], [12.0, 10.0], [16.0, 10.0], [22.0, 10.0],
         [26.0, 10.0], [26.0, 18.0]]
  hall_loop: [[1.5, 7.5], [12.0, 7.5], [12.0, 17.0], [1.5, 17.0], [1.5, 8.0]]
  cross: [[1.5, 10.0], [6.5, 10.0], [12.0, 10.0], [22.0, 10.0]]
  diagonal: [[1.5, 18.5], [2.5, 12.0], [6.5, 7.0], [11.0, 7.0], [12.5, 1.5]]
chairs:
  - {x: 8.0, y: 1.4, yaw_deg: 90.0, route: main, access: 2}
  - {x: 13.2, y: 16.0, yaw_deg: 180.0, route: hall_loop, access: 2}
talk_spots:
  - {x: 9.5, y: 6.0, route: main, access: 3}
  - {x: 6.5, y: 11.8, route: cross, access: 1}
crowd_areas:
  - [1.0, 8.0, 8.0, 14.0]
  - [15.0, 9.0, 22.0, 11.0]
  - [25.0, 13.0, 27.0, 19.0]
designated_route: main
combined: {route: main, stand_at: 1, chair: 0, talk_spot: 0}
