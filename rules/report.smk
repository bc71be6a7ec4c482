# Stage: report. Rules arrive with their issue (see README, 'Status').
