# The published quarter car (Lin and Kanellakopoulos 1997; paper section 4). SI units.
name: paper
body_mass: 290.0          # Mb, kg
wheel_mass: 59.0          # Mus, kg
spring_stiffness: 16812.0 # Ka, N/m
tire_stiffness: 190000.0  # Kt, N/m
damping: 1000.0           # Ca, N s/m
