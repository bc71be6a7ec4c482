# Stage: kinematics. Rules arrive with their issue (see README, 'Status').
