# Stage: model. Rules arrive with their issue (see README, 'Status').
