<?xml version="1.0" encoding="UTF-8" ?>
<!-- Authored by gaitflow (not part of CEINMS-RT/LowerLimbModel): maps the columns of XLD.mot
     (l_ground_* = left foot, ground_* = right foot, per data/SOURCES.md) to the feet of gait2392.osim. -->
<OpenSimDocument Version="40000">
	<ExternalLoads name="Subj06walk_45">
		<objects>
			<ExternalForce name="Right_GRF">
				<applied_to_body>calcn_r</applied_to_body>
				<force_expressed_in_body>ground</force_expressed_in_body>
				<point_expressed_in_body>ground</point_expressed_in_body>
				<force_identifier>ground_force_v</force_identifier>
				<point_identifier>ground_force_p</point_identifier>
				<torque_identifier>ground_torque_</torque_identifier>
			</ExternalForce>
			<ExternalForce name="Left_GRF">
				<applied_to_body>calcn_l</applied_to_body>
				<force_expressed_in_body>ground</force_expressed_in_body>
				<point_expressed_in_body>ground</point_expressed_in_body>
				<force_identifier>l_ground_force_v</force_identifier>
				<point_identifier>l_ground_force_p</point_identifier>
				<torque_identifier>l_ground_torque_</torque_identifier>
			</ExternalForce>
		</objects>
		<groups />
		<datafile>XLD.mot</datafile>
	</ExternalLoads>
</OpenSimDocument>
