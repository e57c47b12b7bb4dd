components:
  schemas:
    AdapterModel:
      description: 'The adapter process: the real-time loop, in an interpreter of its own.'
      properties:
        lookahead:
          description: 'Buffered mode: set-points queued this far ahead, s.'
          title: Lookahead
          type: number
        mode:
          enum:
          - BUFFERED
          - LIVE
          title: Mode
          type: string
        pid:
          title: Pid
          type: integer
        rate_hz:
          description: Set-point rate, Hz.
          title: Rate Hz
          type: number
        realtime_priority:
          anyOf:
          - type: integer
          - type: 'null'
          description: SCHED_FIFO priority asked for the loop.
          title: Realtime Priority
        started_at:
          format: date-time
          title: Started At
          type: string
      required:
      - pid
      - mode
      - rate_hz
      - lookahead
      - realtime_priority
      - started_at
      title: AdapterModel
      type: object
    CertificateModel:
      description: What the independent check of a plan found.
      properties:
        binding:
          description: The constraint closest to its limit, and where.
          title: Binding
          type: string
        ends:
          default: []
          description: The motion's ends against the requested ones, where the check was given them (a
            planner gives its request's; empty otherwise and for older plans).
          items:
            $ref: '#/components/schemas/EndGapModel'
          title: Ends
          type: array
        exact:
          anyOf:
          - type: boolean
          - type: 'null'
          description: 'Whether that is the planner''s own law (false: interpolated samples).'
          title: Exact
        min_direct_singularity:
          anyOf:
          - type: number
          - type: 'null'
          description: Smallest direct measure (1).
          title: Min Direct Singularity
        min_inverse_singularity:
          anyOf:
          - type: number
          - type: 'null'
          description: Smallest inverse angle, rad.
          title: Min Inverse Singularity
        min_joint_margin:
          anyOf:
          - type: number
          - type: 'null'
          description: Smallest joint-angle margin, rad.
          title: Min Joint Margin
        min_work_volume_margin:
          anyOf:
          - type: number
          - type: 'null'
          description: Smallest length margin, m.
          title: Min Work Volume Margin
        motion:
          default: ''
          description: 'What was checked: the planner''s law, or Hermite interpolation.'
          title: Motion
          type: string
        points:
          default: 0
          description: Instants evaluated.
          title: Points
          type: integer
        rate_hz:
          description: Rate of the check's uniform first pass, Hz (both sides of every knot and the inside
            of every segment are checked whatever it is).
          title: Rate Hz
          type: number
        ratios:
          items:
            $ref: '#/components/schemas/LimitRatioModel'
          title: Ratios
          type: array
      required:
      - rate_hz
      - ratios
      - min_work_volume_margin
      - min_joint_margin
      - min_direct_singularity
      - min_inverse_singularity
      - binding
      title: CertificateModel
      type: object
    ControllerResource:
      description: The three motor controllers.
      properties:
        active_faults:
          additionalProperties:
            items:
              type: string
            type: array
          description: Faults whose cause persists (a reset is refused while there are any).
          title: Active Faults
          type: object
        adapter:
          anyOf:
          - $ref: '#/components/schemas/AdapterModel'
          - type: 'null'
          description: The adapter process that runs the real-time loop.
        connected:
          title: Connected
          type: boolean
        controller:
          description: 'The controller setting, a controller URL: mock, three tcp:// or serial:// line-protocol
            controllers, or canopen://<interface>/<channel>?nodes=... (CiA 402).'
          title: Controller
          type: string
        error:
          default: ''
          description: Why the controllers could not be asked, when they could not.
          title: Error
          type: string
        estop_latched:
          title: Estop Latched
          type: boolean
        estop_reason:
          title: Estop Reason
          type: string
        faults:
          additionalProperties:
            items:
              type: string
            type: array
          description: Latched faults by motor index.
          title: Faults
          type: object
        homed:
          title: Homed
          type: boolean
        homing:
          default: false
          description: Homing is under way.
          title: Homing
          type: boolean
        homing_required:
          description: 'Position unknown (after a crash or before homing): home before executing.'
          title: Homing Required
          type: boolean
        positions:
          description: Measured motor centres (3, 2), m.
          items:
            items:
              type: number
            type: array
          title: Positions
          type: array
        running:
          anyOf:
          - type: string
          - type: 'null'
          description: The execution running, if any.
          title: Running
        states:
          description: Drive state of each controller.
          items:
            type: string
          title: States
          type: array
      required:
      - controller
      - connected
      - homed
      - homing_required
      - estop_latched
      - estop_reason
      - states
      - faults
      - active_faults
      - positions
      - running
      title: ControllerResource
      type: object
    EStopResult:
      description: What an e-stop did (it latched before its body was read).
      properties:
        already_latched:
          description: The e-stop was latched before this one.
          title: Already Latched
          type: boolean
        body:
          description: 'What became of the request body: ''none'', ''reason read'', or ''ignored: why''.'
          title: Body
          type: string
        controller:
          $ref: '#/components/schemas/ControllerResource'
        controllers:
          description: 'Per motor: ''latched'' when the controller acknowledged its e-stop, otherwise
            why not (its own watchdog stops it then).'
          items:
            type: string
          title: Controllers
          type: array
        escalated:
          anyOf:
          - type: string
          - type: 'null'
          description: The reason of the stop it turned into an e-stop (a stop was under way); null when
            none was, or when an e-stop already was (a second e-stop escalates nothing).
          title: Escalated
        execution:
          anyOf:
          - type: string
          - type: 'null'
          description: 'The execution it stopped (null: none was running).'
          title: Execution
        latched:
          const: true
          default: true
          description: 'The latch is set: executions are refused until a reset.'
          title: Latched
          type: boolean
        reason:
          description: The latch's reason (the first e-stop's, when it was).
          title: Reason
          type: string
      required:
      - reason
      - already_latched
      - execution
      - escalated
      - controllers
      - body
      - controller
      title: EStopResult
      type: object
    EndGapModel:
      description: How far one end of a plan's motion is from the requested state there.
      properties:
        angular_velocity:
          description: '|omega - omega requested|, rad/s.'
          title: Angular Velocity
          type: number
        end:
          description: '"start" (t = 0) or "goal" (t = duration).'
          title: End
          type: string
        position:
          anyOf:
          - type: number
          - type: 'null'
          description: 'Distance of K* from the requested position, m; null: no pose requested.'
          title: Position
        rotation:
          anyOf:
          - type: number
          - type: 'null'
          description: 'Angle between the motion''s and the requested orientation, rad; null: no pose
            requested.'
          title: Rotation
        velocity:
          description: '|v - v requested| (rest unless asked), m/s.'
          title: Velocity
          type: number
      required:
      - end
      - position
      - rotation
      - velocity
      - angular_velocity
      title: EndGapModel
      type: object
    ExecutionCreate:
      additionalProperties: false
      description: Run a stored plan on the controller.
      properties:
        approach:
          default: false
          description: 'Move to the plan''s first set-point first (an approach: a certified plan from
            where the motors are to the plan''s start) when the motors are beyond the start tolerance;
            refused otherwise.'
          title: Approach
          type: boolean
        payload:
          anyOf:
          - $ref: '#/components/schemas/PayloadModel'
          - type: 'null'
          description: 'What the platform carries for this execution. When omitted, the cell''s configured
            payload (GET /v1/robot: params.payload; an empty platform when absent there). A plan made
            for another payload is refused with a 409 payload-mismatch naming both and every differing
            field; nothing moves.'
        plan_id:
          description: A plan whose status is done.
          maxLength: 64
          title: Plan Id
          type: string
      required:
      - plan_id
      title: ExecutionCreate
      type: object
    ExecutionLinks:
      description: Related resources.
      properties:
        plan:
          anyOf:
          - type: string
          - type: 'null'
          title: Plan
        self:
          title: Self
          type: string
        stop:
          title: Stop
          type: string
        tracking:
          title: Tracking
          type: string
      required:
      - self
      - tracking
      - stop
      - plan
      title: ExecutionLinks
      type: object
    ExecutionList:
      description: A page of executions, newest first.
      properties:
        items:
          items:
            $ref: '#/components/schemas/ExecutionResource'
          title: Items
          type: array
        limit:
          title: Limit
          type: integer
        offset:
          title: Offset
          type: integer
        total:
          title: Total
          type: integer
      required:
      - items
      - total
      - limit
      - offset
      title: ExecutionList
      type: object
    ExecutionResource:
      description: One execution of a plan on the controller.
      properties:
        approach:
          description: Whether an approach move ran first.
          title: Approach
          type: boolean
        created_at:
          format: date-time
          title: Created At
          type: string
        detail:
          title: Detail
          type: string
        duration:
          anyOf:
          - type: number
          - type: 'null'
          description: Duration of the plan, s.
          title: Duration
        finished_at:
          anyOf:
          - format: date-time
            type: string
          - type: 'null'
          title: Finished At
        id:
          description: Execution id.
          title: Id
          type: string
        links:
          $ref: '#/components/schemas/ExecutionLinks'
        max_tracking_error:
          anyOf:
          - type: number
          - type: 'null'
          description: Largest tracking error so far, m (null while pending).
          title: Max Tracking Error
        min_lookahead:
          anyOf:
          - type: number
          - type: 'null'
          description: 'Buffered mode: the least time of queued set-points left ahead of trajectory time
            during the execution, by the host''s clock, s (lookahead_s at best; near 0 the queues nearly
            ran dry: the host fell behind, as before a host_stall). Measured until the motion''s end is
            queued; null in live mode, before the queues started, when the whole motion was queued before
            it started (shorter than lookahead_s: no queue could run dry), and for executions recorded
            before this field.'
          title: Min Lookahead
        payload:
          anyOf:
          - $ref: '#/components/schemas/PayloadModel'
          - type: 'null'
          description: 'What the platform carried (the plan was made for it); null: nothing.'
        payload_from:
          anyOf:
          - enum:
            - request
            - cell
            type: string
          - type: 'null'
          description: '"request": the execution request named the payload; "cell": the cell''s configured
            payload; null for executions recorded before payloads.'
          title: Payload From
        plan_id:
          anyOf:
          - type: string
          - type: 'null'
          title: Plan Id
        plan_time:
          anyOf:
          - type: number
          - type: 'null'
          description: Plan time reached, s.
          title: Plan Time
        progress:
          anyOf:
          - type: number
          - type: 'null'
          description: Fraction of the plan executed (the controllers' trajectory time over the duration),
            [0, 1].
          title: Progress
        reason:
          anyOf:
          - type: string
          - type: 'null'
          description: 'Why it ended or is stopping: completed, stop_requested, shutdown, estop, following_error,
            feedback_lost, feedback_stale, host_stall, link_lost, controller_fault, setpoint_refused,
            end_tolerance, adapter_crash, internal_error. setpoint_refused: a controller refused a set-point
            (detail: controller, command LSP/SP, the drive''s code and text, plan time); the motion was
            stopped under control. Fix what the code names (a plan or limits the drive cannot follow,
            its mode, its units) before running it again.'
          title: Reason
        state:
          enum:
          - pending
          - approaching
          - running
          - stopping
          - completed
          - stopped
          - aborted
          title: State
          type: string
        timing:
          anyOf:
          - $ref: '#/components/schemas/TimingModel'
          - type: 'null'
        tracking_error:
          anyOf:
          - type: number
          - type: 'null'
          description: 'Latest largest distance of a measured motor centre from its set-point, m (only
            while this server process runs the execution or ran it; null while pending: nothing measured
            yet).'
          title: Tracking Error
        underruns:
          anyOf:
          - type: integer
          - type: 'null'
          description: Buffered-mode underruns the controllers reported.
          title: Underruns
      required:
      - id
      - plan_id
      - state
      - reason
      - detail
      - created_at
      - finished_at
      - approach
      - progress
      - plan_time
      - duration
      - tracking_error
      - max_tracking_error
      - underruns
      - timing
      - links
      title: ExecutionResource
      type: object
    ForwardRequest:
      additionalProperties: false
      description: Motor centres.
      properties:
        motors:
          description: 'Shape (3, 2): motor centres (x, y) in N, m.'
          items:
            items:
              maximum: 100.0
              minimum: -100.0
              type: number
            maxItems: 2
            minItems: 2
            type: array
          maxItems: 3
          minItems: 3
          title: Motors
          type: array
      required:
      - motors
      title: ForwardRequest
      type: object
    ForwardResponse:
      description: Every real assembly mode, platform above the table first; why there is none.
      properties:
        out_of_reach:
          description: Motor pairs farther apart than any assembly allows (each one alone rules out every
            pose), farthest over first; empty when poses is not empty.
          items:
            $ref: '#/components/schemas/OutOfReachModel'
          title: Out Of Reach
          type: array
        poses:
          items:
            $ref: '#/components/schemas/PoseOut'
          title: Poses
          type: array
        reason:
          anyOf:
          - type: string
          - type: 'null'
          description: 'Why the links cannot close when poses is empty (null otherwise): the motor pairs
            farther apart than the links reach, with how much, and motors off the table.'
          title: Reason
      required:
      - poses
      title: ForwardResponse
      type: object
    Health:
      description: Liveness or readiness.
      properties:
        checks:
          additionalProperties:
            type: string
          title: Checks
          type: object
        status:
          const: ok
          title: Status
          type: string
      required:
      - status
      title: Health
      type: object
    IntervalModel:
      description: A time interval, s since the execution started.
      properties:
        end:
          title: End
          type: number
        start:
          title: Start
          type: number
      required:
      - start
      - end
      title: IntervalModel
      type: object
    InverseRequest:
      additionalProperties: false
      description: Poses to place the motors for.
      properties:
        poses:
          items:
            $ref: '#/components/schemas/PoseModel'
          maxItems: 10000
          minItems: 1
          title: Poses
          type: array
      required:
      - poses
      title: InverseRequest
      type: object
    InverseResponse:
      description: The inverse kinematics of each pose, in request order (one unreachable fails no other).
      properties:
        all_reachable:
          title: All Reachable
          type: boolean
        poses:
          items:
            $ref: '#/components/schemas/InverseSolutionModel'
          title: Poses
          type: array
        unreachable:
          description: Indices of the unreachable poses.
          items:
            type: integer
          title: Unreachable
          type: array
      required:
      - all_reachable
      - unreachable
      - poses
      title: InverseResponse
      type: object
    InverseSolutionModel:
      description: The inverse kinematics of one pose (``Robot.solve_inverse``).
      properties:
        elevations:
          description: 'Shape (3,): link elevations, rad.'
          items:
            anyOf:
            - type: number
            - type: 'null'
          title: Elevations
          type: array
        motors:
          description: 'Shape (3, 2): motor centres (x, y) in N, m; null for a link whose height cannot
            be reached (then the link''s other constraints are undefined).'
          items:
            items:
              anyOf:
              - type: number
              - type: 'null'
            type: array
          title: Motors
          type: array
        reachable:
          description: Every constraint of the work volume holds.
          title: Reachable
          type: boolean
        violations:
          description: Why the pose is unreachable (empty when reachable).
          items:
            $ref: '#/components/schemas/ViolationModel'
          title: Violations
          type: array
      required:
      - reachable
      - motors
      - elevations
      - violations
      title: InverseSolutionModel
      type: object
    LimitRatioModel:
      description: The largest use of one limit over a plan.
      properties:
        axis:
          description: '"motor 1 y" or "platform".'
          title: Axis
          type: string
        bound:
          anyOf:
          - type: number
          - type: 'null'
          description: Upper bound of the ratio between the instants checked; the plan is rejected when
            it exceeds 1 + tolerance. Null in certificates of older plans.
          title: Bound
        name:
          description: '"force", "velocity", "acceleration", "jerk", ...'
          title: Name
          type: string
        ratio:
          anyOf:
          - type: number
          - type: 'null'
          description: Largest |value| / limit the motion reaches, in continuous time (1 is at the limit).
          title: Ratio
        time:
          anyOf:
          - type: number
          - type: 'null'
          description: When, s.
          title: Time
        tolerance:
          anyOf:
          - type: number
          - type: 'null'
          description: How far above 1 the ratio may go before the plan is rejected (0.001 is 0.1 %);
            null in certificates of older plans.
          title: Tolerance
      required:
      - name
      - ratio
      - time
      - axis
      title: LimitRatioModel
      type: object
    LimitsModel:
      additionalProperties: false
      description: Limits per motor axis and of the platform; omitted members take the defaults.
      properties:
        acceleration:
          anyOf:
          - exclusiveMinimum: 0.0
            maximum: 1000000.0
            type: number
          - type: 'null'
          description: Largest acceleration per motor axis, m/s^2; none when null.
          title: Acceleration
        force:
          default: 13.0
          description: Largest force per motor axis, N.
          exclusiveMinimum: 0.0
          maximum: 1000000.0
          title: Force
          type: number
        jerk:
          anyOf:
          - exclusiveMinimum: 0.0
            maximum: 1000000.0
            type: number
          - type: 'null'
          description: 'Largest jerk per motor axis, m/s^3: held by method "optimal" (a jerk-limited solve,
            tens of seconds: give time_budget_s), refused by method "path".'
          title: Jerk
        platform_angular_speed:
          anyOf:
          - exclusiveMinimum: 0.0
            maximum: 1000000.0
            type: number
          - type: 'null'
          description: Largest angular speed of the platform, rad/s.
          title: Platform Angular Speed
        platform_speed:
          anyOf:
          - exclusiveMinimum: 0.0
            maximum: 1000000.0
            type: number
          - type: 'null'
          description: Largest speed of K*, m/s.
          title: Platform Speed
        singularity_margin:
          default: 0.02
          description: Smallest direct-singularity measure (1) and angle (rad).
          exclusiveMaximum: 1.0
          minimum: 0.0
          title: Singularity Margin
          type: number
        table_margin:
          default: 0.0
          description: Extra distance of the motors from the table edge, m.
          maximum: 1.0
          minimum: 0.0
          title: Table Margin
          type: number
        velocity:
          default: 1.0
          description: Largest speed per motor axis, m/s.
          exclusiveMinimum: 0.0
          maximum: 1000000.0
          title: Velocity
          type: number
      title: LimitsModel
      type: object
    Links:
      description: Related resources.
      properties:
        request:
          title: Request
          type: string
        self:
          title: Self
          type: string
        trajectory:
          title: Trajectory
          type: string
      required:
      - self
      - trajectory
      - request
      title: Links
      type: object
    OutOfReachModel:
      description: Two motors too far apart for their links to meet the platform.
      properties:
        distance_m:
          description: Distance between the two motor centres, m.
          title: Distance M
          type: number
        excess_m:
          description: distance_m - reach_m, m (positive).
          title: Excess M
          type: number
        links:
          description: The two links (and motors), 0 to 2.
          items:
            type: integer
          title: Links
          type: array
        reach_m:
          description: 'Most it can be: two link lengths plus the platform''s joint spacing, m.'
          title: Reach M
          type: number
      required:
      - links
      - distance_m
      - reach_m
      - excess_m
      title: OutOfReachModel
      type: object
    PayloadModel:
      additionalProperties: false
      description: 'What the platform carries: a rigid body fixed to the platform frame K.


        The inertia must be symmetric and positive semi-definite, with principal

        moments meeting the triangle inequality (each at most the sum of the other

        two); a 422 names the member and the rule it breaks.'
      properties:
        com_m:
          description: 'Centre of mass in the platform frame K, from K*, m; at most 1 m from K* (not mm:
            a part''s is centimetres from K*).'
          examples:
          - - 0.0
            - 0.0
            - 0.03
          items:
            maximum: 1000000.0
            minimum: -1000000.0
            type: number
          maxItems: 3
          minItems: 3
          title: Com M
          type: array
        inertia_kg_m2:
          anyOf:
          - items:
              items:
                maximum: 1000.0
                minimum: -1000.0
                type: number
              maxItems: 3
              minItems: 3
              type: array
            maxItems: 3
            minItems: 3
            type: array
          - type: 'null'
          description: Inertia about the payload's own centre of mass, in K, kg m^2 (rows); a point mass
            when omitted.
          title: Inertia Kg M2
        mass_kg:
          description: Mass, kg.
          examples:
          - 0.2
          exclusiveMinimum: 0.0
          maximum: 1000.0
          title: Mass Kg
          type: number
      required:
      - mass_kg
      - com_m
      title: PayloadModel
      type: object
    PlanCreate:
      additionalProperties: false
      description: A request for a plan through poses, from the first (start) to the last (goal).
      properties:
        end_speed:
          anyOf:
          - maximum: 100.0
            minimum: 0.0
            type: number
          - type: 'null'
          description: 'Method "path": path speed at the goal, m/s; at rest when omitted.'
          title: End Speed
        end_twist:
          anyOf:
          - items:
              maximum: 100.0
              minimum: -100.0
              type: number
            maxItems: 6
            minItems: 6
            type: array
          - type: 'null'
          description: 'Method "optimal": the twist at the goal, as start_twist; at rest.'
          title: End Twist
        limits:
          anyOf:
          - $ref: '#/components/schemas/LimitsModel'
          - type: 'null'
          description: Limits; the defaults when omitted.
        method:
          default: path
          description: '"path": time-optimal along the path through the waypoints (toppra); "optimal":
            time-optimal between start and goal through the intermediate waypoints as via points (CasADi/IPOPT).'
          enum:
          - path
          - optimal
          title: Method
          type: string
        name:
          anyOf:
          - maxLength: 200
            type: string
          - type: 'null'
          description: A label to find the plan by.
          title: Name
        payload:
          anyOf:
          - $ref: '#/components/schemas/PayloadModel'
          - type: 'null'
          description: What the platform carries; nothing when omitted.
        start_speed:
          anyOf:
          - maximum: 100.0
            minimum: 0.0
            type: number
          - type: 'null'
          description: 'Method "path": path speed ds/dt at the start, m/s of the path parameter (metres
            plus the platform radius times radians along a straight path: the platform''s speed for a
            translation); at rest when omitted. Too fast a speed fails the plan with the largest feasible
            one.'
          title: Start Speed
        start_twist:
          anyOf:
          - items:
              maximum: 100.0
              minimum: -100.0
              type: number
            maxItems: 6
            minItems: 6
            type: array
          - type: 'null'
          description: 'Method "optimal": the platform''s twist at the start, [vx, vy, vz, wx, wy, wz]:
            the velocity of K* (m/s) and the angular velocity of K (rad/s), both in N; at rest when omitted.
            A twist over a limit at that pose fails the plan naming the limit and the motor axis.'
          examples:
          - - 0.3
            - 0.0
            - 0.0
            - 0.0
            - 0.0
            - 0.5
          title: Start Twist
        time_budget_s:
          anyOf:
          - exclusiveMinimum: 0.0
            maximum: 3600.0
            type: number
          - type: 'null'
          description: Longest planning may take, s; the server's cap when omitted. Above the cap (PLANAR_PLAN_TIME_BUDGET_S)
            the request is a 422 naming it.
          title: Time Budget S
        waypoints:
          description: Start, intermediate poses, goal.
          items:
            $ref: '#/components/schemas/PoseModel'
          maxItems: 10000
          minItems: 2
          title: Waypoints
          type: array
      required:
      - waypoints
      title: PlanCreate
      type: object
    PlanList:
      description: A page of plans, newest first.
      properties:
        items:
          items:
            $ref: '#/components/schemas/PlanResource'
          title: Items
          type: array
        limit:
          title: Limit
          type: integer
        offset:
          title: Offset
          type: integer
        total:
          description: Plans matching the filters.
          title: Total
          type: integer
      required:
      - items
      - total
      - limit
      - offset
      title: PlanList
      type: object
    PlanRequest:
      description: The request a plan was made from, as stored (a body for ``POST /v1/plans``).
      properties:
        end_speed:
          anyOf:
          - type: number
          - type: 'null'
          description: 'Path speed at the goal, m/s; null: at rest.'
          title: End Speed
        end_twist:
          anyOf:
          - items:
              type: number
            type: array
          - type: 'null'
          description: 'Twist at the goal (v m/s, omega rad/s, in N); null: at rest.'
          title: End Twist
        limits:
          additionalProperties:
            anyOf:
            - type: number
            - type: 'null'
          description: The limits planned with (the defaults filled in), SI units.
          title: Limits
          type: object
        method:
          description: '"path" or "optimal".'
          title: Method
          type: string
        name:
          anyOf:
          - type: string
          - type: 'null'
          title: Name
        payload:
          anyOf:
          - $ref: '#/components/schemas/PayloadModel'
          - type: 'null'
          description: What the platform carries (its JSON form); null for nothing.
        start_speed:
          anyOf:
          - type: number
          - type: 'null'
          description: 'Path speed at the start, m/s; null: at rest.'
          title: Start Speed
        start_twist:
          anyOf:
          - items:
              type: number
            type: array
          - type: 'null'
          description: 'Twist at the start (v m/s, omega rad/s, in N); null: at rest.'
          title: Start Twist
        time_budget_s:
          anyOf:
          - type: number
          - type: 'null'
          description: The time budget asked for, s.
          title: Time Budget S
        waypoints:
          description: 'The waypoints as received: position (m), and quaternion or rpy_deg.'
          items:
            additionalProperties:
              items:
                type: number
              type: array
            type: object
          title: Waypoints
          type: array
      required:
      - method
      - waypoints
      - limits
      - name
      - time_budget_s
      title: PlanRequest
      type: object
    PlanResource:
      description: 'A plan: its request, status, and once done its summary and certificate.'
      properties:
        certificate:
          anyOf:
          - $ref: '#/components/schemas/CertificateModel'
          - type: 'null'
          description: Validation result, once done.
        created_at:
          format: date-time
          title: Created At
          type: string
        duration:
          anyOf:
          - type: number
          - type: 'null'
          description: Duration of the trajectory, s, once done.
          title: Duration
        error:
          anyOf:
          - $ref: '#/components/schemas/Problem'
          - type: 'null'
          description: Why the plan failed (the planner's explanation).
        finished_at:
          anyOf:
          - format: date-time
            type: string
          - type: 'null'
          title: Finished At
        id:
          description: Plan id.
          title: Id
          type: string
        limits:
          $ref: '#/components/schemas/LimitsModel'
        links:
          $ref: '#/components/schemas/Links'
        method:
          description: 'The method asked for: "path" or "optimal".'
          title: Method
          type: string
        name:
          anyOf:
          - type: string
          - type: 'null'
          title: Name
        optimal_failure:
          anyOf:
          - type: string
          - type: 'null'
          description: Why the optimal planner fell back to the path plan (Plan.stats["optimal_failure"]);
            null without a fallback.
          title: Optimal Failure
        payload:
          anyOf:
          - $ref: '#/components/schemas/PayloadModel'
          - type: 'null'
          description: 'What the platform carries in this plan (it was planned and is validated for it;
            an execution must state the same); null: an empty platform.'
        plan_method:
          anyOf:
          - type: string
          - type: 'null'
          description: 'What the done plan is (Plan.method): "path", "optimal", or "path (optimal failed)"
            when method "optimal" fell back to the path plan; null until done (and for plans done before
            it was recorded).'
          title: Plan Method
        planning_time:
          anyOf:
          - type: number
          - type: 'null'
          description: Wall time of the planner, s, once finished.
          title: Planning Time
        samples:
          anyOf:
          - type: integer
          - type: 'null'
          description: Stored samples, once done.
          title: Samples
        started_at:
          anyOf:
          - format: date-time
            type: string
          - type: 'null'
          title: Started At
        status:
          $ref: '#/components/schemas/PlanStatus'
        updated_at:
          format: date-time
          title: Updated At
          type: string
        waypoints:
          description: Number of waypoints requested.
          title: Waypoints
          type: integer
      required:
      - id
      - name
      - method
      - status
      - created_at
      - updated_at
      - started_at
      - finished_at
      - waypoints
      - limits
      - duration
      - samples
      - planning_time
      - certificate
      - error
      - links
      title: PlanResource
      type: object
    PlanStatus:
      description: 'Where a plan is in its life: queued, running, then done or failed (see TRANSITIONS).'
      enum:
      - queued
      - running
      - done
      - failed
      title: PlanStatus
      type: string
    PoseModel:
      additionalProperties: false
      description: 'A platform pose: K* in the table frame N and the orientation of K.


        Give the orientation as a scalar-last unit quaternion ``[x, y, z, w]``

        (its norm within 1e-6 of 1) or as roll, pitch, yaw in degrees about N''s

        x, y, z (``R = Rz(yaw) Ry(pitch) Rx(roll)``); with neither, the platform

        is level.'
      properties:
        position:
          description: 'Position of K* in N, m (not mm: the robot reaches some 0.2 m high).'
          examples:
          - - 0.0
            - 0.0
            - 0.13
          items:
            maximum: 1000000.0
            minimum: -1000000.0
            type: number
          maxItems: 3
          minItems: 3
          title: Position
          type: array
        quaternion:
          anyOf:
          - items:
              type: number
            maxItems: 4
            minItems: 4
            type: array
          - type: 'null'
          description: Scalar-last unit quaternion [x, y, z, w]; |q| within 1e-6 of 1.
          title: Quaternion
        rpy_deg:
          anyOf:
          - items:
              maximum: 360.0
              minimum: -360.0
              type: number
            maxItems: 3
            minItems: 3
            type: array
          - type: 'null'
          description: Roll, pitch, yaw about N's x, y, z, degrees.
          title: Rpy Deg
      required:
      - position
      title: PoseModel
      type: object
    PoseOut:
      description: A pose in both orientation forms.
      properties:
        position:
          description: K* in N, m.
          items:
            type: number
          title: Position
          type: array
        quaternion:
          description: Scalar-last unit quaternion [x, y, z, w].
          items:
            type: number
          title: Quaternion
          type: array
        rpy_deg:
          description: Roll, pitch, yaw about N's x, y, z, degrees.
          items:
            type: number
          title: Rpy Deg
          type: array
      required:
      - position
      - quaternion
      - rpy_deg
      title: PoseOut
      type: object
    Problem:
      additionalProperties: true
      description: RFC 9457 problem details; extension members depend on ``type``.
      properties:
        detail:
          anyOf:
          - type: string
          - type: 'null'
          description: What went wrong this time.
          title: Detail
        instance:
          anyOf:
          - type: string
          - type: 'null'
          description: The request path it happened at.
          title: Instance
        status:
          anyOf:
          - type: integer
          - type: 'null'
          description: HTTP status code.
          title: Status
        title:
          description: Short summary of the kind of problem.
          title: Title
          type: string
        type:
          default: about:blank
          description: URI of the kind of problem.
          title: Type
          type: string
      required:
      - title
      title: Problem
      type: object
    RejectionModel:
      description: One reason a plan fails validation.
      properties:
        check:
          title: Check
          type: string
        detail:
          title: Detail
          type: string
        sample:
          anyOf:
          - type: integer
          - type: 'null'
          title: Sample
        time:
          anyOf:
          - type: number
          - type: 'null'
          title: Time
      required:
      - check
      - time
      - sample
      - detail
      title: RejectionModel
      type: object
    RobotInfo:
      description: The robot the service plans for.
      properties:
        default_limits:
          $ref: '#/components/schemas/LimitsModel'
        home_pose:
          $ref: '#/components/schemas/PoseOut'
        params:
          additionalProperties: true
          description: Robot parameters, SI units.
          title: Params
          type: object
        variant:
          description: Joint order.
          title: Variant
          type: string
      required:
      - variant
      - params
      - home_pose
      - default_limits
      title: RobotInfo
      type: object
    SetpointsModel:
      description: 'Set-points executed (decimated, as stored).


        Buffered, each is recorded once the controllers reached it: what a stop''s cut

        dropped, or a controllers'' own stop left queued, was never executed and is

        not among them.'
      properties:
        plan_time:
          description: Plan time of each, s; null for the approach move and for stops.
          items:
            anyOf:
            - type: number
            - type: 'null'
          title: Plan Time
          type: array
        positions:
          description: Motor centres (N, 3, 2), m.
          items:
            items:
              items:
                type: number
              type: array
            type: array
          title: Positions
          type: array
        t:
          description: s since the execution started (when each was due).
          items:
            type: number
          title: T
          type: array
      required:
      - t
      - plan_time
      - positions
      title: SetpointsModel
      type: object
    TimingModel:
      description: 'Timing of the real-time loop: lateness of wake-ups behind their deadlines.'
      properties:
        cycles:
          title: Cycles
          type: integer
        longest_gap:
          description: Longest time between two executed cycles, s.
          title: Longest Gap
          type: number
        max:
          description: s.
          title: Max
          type: number
        missed:
          description: Cycles skipped (set-points never sent).
          title: Missed
          type: integer
        p50:
          description: s.
          title: P50
          type: number
        p99:
          description: s.
          title: P99
          type: number
      required:
      - cycles
      - missed
      - p50
      - p99
      - max
      - longest_gap
      title: TimingModel
      type: object
    TrackingResponse:
      description: What was sent and what was measured (decimated, as stored), against time.
      properties:
        approach:
          anyOf:
          - $ref: '#/components/schemas/IntervalModel'
          - type: 'null'
          description: The approach move to the plan's first set-point, if one ran.
        execution_id:
          title: Execution Id
          type: string
        max_tracking_error:
          anyOf:
          - type: number
          - type: 'null'
          description: m.
          title: Max Tracking Error
        measured:
          description: Measured motor centres at each feedback time (N, 3, 2), m.
          items:
            items:
              items:
                type: number
              type: array
            type: array
          title: Measured
          type: array
        plan_start:
          anyOf:
          - type: number
          - type: 'null'
          description: When plan time 0 was due, s since the execution started (plan time = t - plan_start);
            null before the plan started.
          title: Plan Start
        setpoints:
          $ref: '#/components/schemas/SetpointsModel'
        state:
          enum:
          - pending
          - approaching
          - running
          - stopping
          - completed
          - stopped
          - aborted
          title: State
          type: string
        t:
          description: Feedback times, s since the execution started.
          items:
            type: number
          title: T
          type: array
        tracking_error:
          description: Largest distance of a measured motor centre from its set-point at each feedback
            time, m.
          items:
            type: number
          title: Tracking Error
          type: array
      required:
      - execution_id
      - state
      - t
      - tracking_error
      - measured
      - setpoints
      - plan_start
      - approach
      - max_tracking_error
      title: TrackingResponse
      type: object
    Trajectory:
      description: Trajectory samples, column-oriented (``api.encoding.trajectory`` names the CSV columns).
      properties:
        accels:
          description: 'Shape (T, 6): m/s^2 and rad/s^2.'
          items:
            items:
              type: number
            type: array
          title: Accels
          type: array
        motor_acceleration:
          description: Shape (T, 3, 2), m/s^2.
          items:
            items:
              items:
                type: number
              type: array
            type: array
          title: Motor Acceleration
          type: array
        motor_force:
          description: Shape (T, 3, 2), N.
          items:
            items:
              items:
                type: number
              type: array
            type: array
          title: Motor Force
          type: array
        motor_velocity:
          description: Shape (T, 3, 2), m/s.
          items:
            items:
              items:
                type: number
              type: array
            type: array
          title: Motor Velocity
          type: array
        motors:
          description: 'Shape (T, 3, 2): motor centres, m.'
          items:
            items:
              items:
                type: number
              type: array
            type: array
          title: Motors
          type: array
        positions:
          description: 'Shape (T, 3): K* in N, m.'
          items:
            items:
              type: number
            type: array
          title: Positions
          type: array
        quaternions:
          description: 'Shape (T, 4): [x, y, z, w].'
          items:
            items:
              type: number
            type: array
          title: Quaternions
          type: array
        times:
          description: Shape (T,), s.
          items:
            type: number
          title: Times
          type: array
        twists:
          description: 'Shape (T, 6): (v, omega), m/s and rad/s.'
          items:
            items:
              type: number
            type: array
          title: Twists
          type: array
      required:
      - times
      - positions
      - quaternions
      - twists
      - accels
      - motors
      - motor_velocity
      - motor_acceleration
      - motor_force
      title: Trajectory
      type: object
    ValidateRequest:
      additionalProperties: false
      description: A plan (the versioned JSON form of ``Plan.to_dict``) to check independently.
      properties:
        end_twist:
          anyOf:
          - items:
              maximum: 100.0
              minimum: -100.0
              type: number
            maxItems: 6
            minItems: 6
            type: array
          - type: 'null'
          description: The requested twist at the goal.
          title: End Twist
        goal:
          anyOf:
          - $ref: '#/components/schemas/PoseModel'
          - type: 'null'
          description: The requested goal, as start (at end_twist, at rest when omitted).
        limits:
          anyOf:
          - $ref: '#/components/schemas/LimitsModel'
          - type: 'null'
          description: Limits; the plan's own when omitted.
        payload:
          anyOf:
          - $ref: '#/components/schemas/PayloadModel'
          - type: 'null'
          description: 'What the platform carries: the plan is judged against the service''s robot carrying
            it. When omitted, the payload the plan was made for (its params.payload; an empty platform
            when it has none). A plan made for another payload is invalid, its rejection (check "robot")
            naming both.'
        plan:
          additionalProperties: true
          description: 'The plan, {"format": "planar-robot/plan", ...}.'
          title: Plan
          type: object
        rate_hz:
          default: 1000.0
          description: Rate of the check's uniform first pass, Hz.
          exclusiveMinimum: 0.0
          maximum: 20000.0
          title: Rate Hz
          type: number
        start:
          anyOf:
          - $ref: '#/components/schemas/PoseModel'
          - type: 'null'
          description: 'The requested start: the motion must begin at this pose (within 1e-5 m and 1e-5
            rad) and at start_twist, at rest when that is omitted. Not compared when omitted.'
        start_twist:
          anyOf:
          - items:
              maximum: 100.0
              minimum: -100.0
              type: number
            maxItems: 6
            minItems: 6
            type: array
          - type: 'null'
          description: The requested twist at the start, [vx, vy, vz, wx, wy, wz] in N (m/s, rad/s), within
            1e-5; with start omitted, the twist alone is compared.
          title: Start Twist
      required:
      - plan
      title: ValidateRequest
      type: object
    ValidateResponse:
      description: The validation result.
      properties:
        certificate:
          anyOf:
          - $ref: '#/components/schemas/CertificateModel'
          - type: 'null'
        rejections:
          items:
            $ref: '#/components/schemas/RejectionModel'
          title: Rejections
          type: array
        valid:
          title: Valid
          type: boolean
      required:
      - valid
      - certificate
      - rejections
      title: ValidateResponse
      type: object
    ValidateStoredRequest:
      additionalProperties: false
      description: Options of the re-check of a stored plan (all optional).
      properties:
        end_twist:
          anyOf:
          - items:
              maximum: 100.0
              minimum: -100.0
              type: number
            maxItems: 6
            minItems: 6
            type: array
          - type: 'null'
          description: The requested twist at the goal.
          title: End Twist
        goal:
          anyOf:
          - $ref: '#/components/schemas/PoseModel'
          - type: 'null'
          description: The requested goal, as start (at end_twist, at rest when omitted).
        limits:
          anyOf:
          - $ref: '#/components/schemas/LimitsModel'
          - type: 'null'
          description: Limits; the plan's own when omitted.
        payload:
          anyOf:
          - $ref: '#/components/schemas/PayloadModel'
          - type: 'null'
          description: 'What the platform carries: the plan is judged against the service''s robot carrying
            it. When omitted, the payload the plan was made for (its params.payload; an empty platform
            when it has none). A plan made for another payload is invalid, its rejection (check "robot")
            naming both.'
        rate_hz:
          default: 1000.0
          description: Rate of the check's uniform first pass, Hz.
          exclusiveMinimum: 0.0
          maximum: 20000.0
          title: Rate Hz
          type: number
        start:
          anyOf:
          - $ref: '#/components/schemas/PoseModel'
          - type: 'null'
          description: 'The requested start: the motion must begin at this pose (within 1e-5 m and 1e-5
            rad) and at start_twist, at rest when that is omitted. Not compared when omitted.'
        start_twist:
          anyOf:
          - items:
              maximum: 100.0
              minimum: -100.0
              type: number
            maxItems: 6
            minItems: 6
            type: array
          - type: 'null'
          description: The requested twist at the start, [vx, vy, vz, wx, wy, wz] in N (m/s, rad/s), within
            1e-5; with start omitted, the twist alone is compared.
          title: Start Twist
      title: ValidateStoredRequest
      type: object
    ViolationModel:
      description: One violated work-volume constraint of a pose.
      properties:
        constraint:
          description: height, table, motor_overlap, joint_limit, link_interference, ...
          title: Constraint
          type: string
        description:
          title: Description
          type: string
        links:
          description: The links (or motors) concerned, 0-based.
          items:
            type: integer
          title: Links
          type: array
        margin:
          anyOf:
          - type: number
          - type: 'null'
          description: 'Signed margin, negative: violated by this much.'
          title: Margin
        unit:
          description: 'Unit of the margin: "m", "rad" or "1".'
          title: Unit
          type: string
      required:
      - constraint
      - links
      - margin
      - unit
      - description
      title: ViolationModel
      type: object
  securitySchemes:
    HTTPBearer:
      description: 'An API token: Authorization: Bearer <token>. Scopes: read, plan, execute.'
      scheme: bearer
      type: http
info:
  description: 'Trajectory planning for the planarly actuated parallel robot (Ben-Horin, Shoham,

    Djerassi). SI units throughout (m, s, N, rad; angles in degrees only where a

    field says `_deg`). Errors are RFC 9457 problem details

    (`application/problem+json`). Every route but `/healthz`, `/readyz` and the

    documentation (`/openapi.json`, `/docs`, `/redoc`) needs

    `Authorization: Bearer <token>`.

    '
  title: planar-robot planning service
  version: 1.0.0
openapi: 3.1.0
paths:
  /healthz:
    get:
      description: Always ``ok`` while the server answers; no token needed.
      operationId: get_health
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Health'
          description: Successful Response
      summary: The process answers (open).
      tags:
      - health
  /metrics:
    get:
      description: The Prometheus text exposition of this process's metrics.
      operationId: get_metrics
      responses:
        '200':
          content:
            text/plain:
              schema:
                type: string
          description: Metrics
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Missing or invalid API token.
        '403':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: The token lacks the scope.
      security:
      - HTTPBearer: []
      summary: Prometheus metrics (read scope).
      tags:
      - health
  /readyz:
    get:
      description: '``ok`` when the plan store answers and takes writes, and a planning worker runs.


        ``checks`` says how many of the planning workers run: one that died (even

        idle) is not counted until it is replaced; with none running, 503.

        ``checks.adapter`` also says whether the adapter process (the controllers)

        answers; planning does not need it, so it does not make the service unready.'
      operationId: get_readiness
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Health'
          description: Successful Response
        '503':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Not ready.
      summary: The store and the planning workers are up (open).
      tags:
      - health
  /v1/controller:
    get:
      description: 'What the three controllers report, the e-stop latch, and the adapter process.


        503 ``adapter-unavailable`` when the adapter process has not answered for a second.'
      operationId: get_controller
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ControllerResource'
          description: Successful Response
        '400':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Malformed request.
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Missing or invalid API token.
        '403':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: The token lacks the scope.
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: 'Invalid request: errors[] point at the offending fields.'
        '503':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Not ready.
      security:
      - HTTPBearer: []
      summary: 'The controllers: connection, homing, e-stop, faults, positions.'
      tags:
      - controller
  /v1/controller/estop:
    post:
      description: 'Latch the e-stop, then read the body for its reason; what it did.


        The latch is set, and ESTOP sent to every controller, before the body is

        read: no body, any content type, malformed JSON, a body of any size, an

        empty or over-long reason or an extra member all latch (the answer''s

        ``body`` says what became of it). A running execution ends ``aborted``

        (reason ``estop``, its ``detail`` naming the body''s reason: its end is

        recorded once the body was read, at most 2 s after the motion is

        over); a stop already under way becomes an e-stop

        (``escalated`` names what it was). New executions are refused until

        ``POST /v1/controller/reset``. Any valid token may e-stop, whatever its

        scopes (a ``read`` token watching the page too); only a missing or wrong

        token is refused (401). 503 when the adapter process could not be

        reached: the e-stop was not delivered (the controllers'' watchdogs stop a

        motion whose adapter is gone).'
      operationId: estop_controller
      requestBody:
        content:
          application/json:
            schema:
              additionalProperties: false
              description: 'Why the e-stop was pressed (optional: an e-stop latches whatever its body).'
              properties:
                reason:
                  default: operator
                  maxLength: 200
                  minLength: 1
                  title: Reason
                  type: string
              title: EStopRequest
              type: object
        description: 'Optional: {"reason": "..."} (JSON or a form). It is read after the e-stop has latched;
          a body that is missing, malformed, too long, or of any type changes nothing but the reason recorded.'
        required: false
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/EStopResult'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Missing or invalid API token.
        '503':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Not ready.
      security:
      - HTTPBearer: []
      summary: 'E-stop: latch, and stop any motion; never refused for its body.'
      tags:
      - controller
  /v1/controller/home:
    post:
      description: 'Home the controllers (required after a crash left the position unknown).


        409 while the e-stop is latched (``estop-latched``), an execution runs

        (``execution-running``), or a controller has faults or is not idle

        (``homing-refused``, naming each; no motor moved). 503 when a controller

        does not answer.'
      operationId: home_controller
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ControllerResource'
          description: Successful Response
        '400':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Malformed request.
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Missing or invalid API token.
        '403':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: The token lacks the scope.
        '409':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: The resource is not in a state that allows this.
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: 'Invalid request: errors[] point at the offending fields.'
        '503':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Not ready.
      security:
      - HTTPBearer: []
      summary: Home the three controllers.
      tags:
      - controller
  /v1/controller/reset:
    post:
      description: 'Release the e-stop and clear the controllers'' faults, reconnecting lost links first.


        A controller whose link was lost (``connected`` false in ``GET

        /v1/controller``) is reconnected, with the other two; the position is

        unknown then: ``homing_required``, and executions are refused until

        ``POST /v1/controller/home``. Refused (409 ``reset-refused``,

        ``persisting`` naming each cause) while a motion is still stopping, a

        fault''s cause persists, or an e-stop latched during the reset; the latch

        stays then. 503 ``controller-unavailable`` (naming the ``controller``)

        when one does not answer or cannot be reconnected.'
      operationId: reset_controller
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ControllerResource'
          description: Successful Response
        '400':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Malformed request.
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Missing or invalid API token.
        '403':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: The token lacks the scope.
        '409':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: The resource is not in a state that allows this.
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: 'Invalid request: errors[] point at the offending fields.'
        '503':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Not ready.
      security:
      - HTTPBearer: []
      summary: Reconnect lost links, release the e-stop latch and clear faults.
      tags:
      - controller
  /v1/executions:
    get:
      description: A page of executions (of one plan), newest first.
      operationId: list_executions
      parameters:
      - description: Only executions of this plan.
        in: query
        name: plan_id
        required: false
        schema:
          anyOf:
          - maxLength: 64
            type: string
          - type: 'null'
          description: Only executions of this plan.
          title: Plan Id
      - description: Page size.
        in: query
        name: limit
        required: false
        schema:
          default: 50
          description: Page size.
          maximum: 200
          minimum: 1
          title: Limit
          type: integer
      - description: To skip.
        in: query
        name: offset
        required: false
        schema:
          default: 0
          description: To skip.
          maximum: 1000000000
          minimum: 0
          title: Offset
          type: integer
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ExecutionList'
          description: Successful Response
        '400':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Malformed request.
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Missing or invalid API token.
        '403':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: The token lacks the scope.
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: 'Invalid request: errors[] point at the offending fields.'
      security:
      - HTTPBearer: []
      summary: Executions, newest first.
      tags:
      - executions
    post:
      description: 'Check the plan and start streaming it to the controllers; 202 with the execution.


        Before any motion the plan is validated against the robot''s default

        limits, every set-point checked (finite, on the table, within the limits)

        and the measured motor positions compared with the first set-point (with

        ``approach``, a certified plan gets there first). A refusal is a 422 whose

        ``refusals`` say why (``check``, ``detail``, ``time``, ``motor_axis``,

        ``value``, ``limit``); another execution running is a 409. An unknown plan

        is a 404; a plan that is not done a 409 ``plan-not-done`` with

        ``status_of_plan``. The plan must

        have been made for the payload the execution states (``payload``; the

        cell''s configured one, ``GET /v1/robot``''s ``params.payload``, when

        omitted): another one is a 409 ``payload-mismatch`` naming both

        (``planned_payload``, ``expected_payload``, ``expected_from``) and every

        differing field (``differences``), before the controllers are asked

        anything. Poll

        ``GET /v1/executions/{execution_id}`` until ``state`` is ``completed``,

        ``stopped`` or ``aborted``.'
      operationId: create_execution
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/ExecutionCreate'
        required: true
      responses:
        '202':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ExecutionResource'
          description: Started; Location names the execution.
        '400':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Malformed request.
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Missing or invalid API token.
        '403':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: The token lacks the scope.
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: No such resource.
        '409':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: The resource is not in a state that allows this.
        '413':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Request body over the size limit.
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: 'Invalid request: errors[] point at the offending fields.'
        '503':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Not ready.
      security:
      - HTTPBearer: []
      summary: Run a stored plan on the controller.
      tags:
      - executions
  /v1/executions/{execution_id}:
    get:
      description: 'State, progress and tracking error of an execution.


        ``state``: ``pending``, ``approaching``, ``running``, ``stopping``, then

        ``completed``, ``stopped`` or ``aborted`` with the ``reason``.


        Executions are kept in the store: one the server was running when it

        stopped is ``aborted`` with reason ``adapter_crash`` after the restart.'
      operationId: get_execution
      parameters:
      - description: Execution id.
        in: path
        name: execution_id
        required: true
        schema:
          description: Execution id.
          maxLength: 64
          title: Execution Id
          type: string
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ExecutionResource'
          description: Successful Response
        '400':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Malformed request.
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Missing or invalid API token.
        '403':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: The token lacks the scope.
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: No such resource.
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: 'Invalid request: errors[] point at the offending fields.'
      security:
      - HTTPBearer: []
      summary: An execution's state, progress and tracking error.
      tags:
      - executions
  /v1/executions/{execution_id}/stop:
    post:
      description: 'Ask for a controlled stop (a ruckig stopping profile, then disable); 202.


        The execution goes ``stopping`` then ``stopped``; the answer shows it once

        its loop has taken the stop (``stopping``, or already ended; at most

        1 s, then as it is). One that has already ended (completed, stopped,

        aborted) is a 409 ``execution-not-running``. Any valid token may stop,

        whatever its scopes: whoever can see the robot can stop it.'
      operationId: stop_execution
      parameters:
      - description: Execution id.
        in: path
        name: execution_id
        required: true
        schema:
          description: Execution id.
          maxLength: 64
          title: Execution Id
          type: string
      responses:
        '202':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ExecutionResource'
          description: Stopping (or already stopped).
        '400':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Malformed request.
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Missing or invalid API token.
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: No such resource.
        '409':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: The resource is not in a state that allows this.
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: 'Invalid request: errors[] point at the offending fields.'
      security:
      - HTTPBearer: []
      summary: Stop an execution under control.
      tags:
      - executions
  /v1/executions/{execution_id}/tracking:
    get:
      description: 'What was sent and what was measured, decimated (``execution_sample_rate_hz``).


        Set-points (``setpoints``: due time, plan time, motor centres) and feedback

        (``t``, ``measured`` motor centres, ``tracking_error``), all on one clock:

        s since the execution started. ``plan_start`` maps it to plan time

        (``t - plan_start``); ``approach`` is the interval of the approach move, if

        one ran. While the execution runs, the series grow as the adapter records them.'
      operationId: get_execution_tracking
      parameters:
      - description: Execution id.
        in: path
        name: execution_id
        required: true
        schema:
          description: Execution id.
          maxLength: 64
          title: Execution Id
          type: string
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/TrackingResponse'
          description: Successful Response
        '400':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Malformed request.
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Missing or invalid API token.
        '403':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: The token lacks the scope.
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: No such resource.
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: 'Invalid request: errors[] point at the offending fields.'
      security:
      - HTTPBearer: []
      summary: Set-points, measured positions and tracking error against time.
      tags:
      - executions
  /v1/kinematics/forward:
    post:
      description: 'Every real assembly mode for the motor centres, the platform above the table first.


        An empty list means the links cannot close for these motors; ``reason``

        then says why (and ``out_of_reach`` lists the motor pairs too far apart).'
      operationId: forward_kinematics
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/ForwardRequest'
        required: true
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ForwardResponse'
          description: Successful Response
        '400':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Malformed request.
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Missing or invalid API token.
        '403':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: The token lacks the scope.
        '413':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Request body over the size limit.
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: 'Invalid request: errors[] point at the offending fields.'
      security:
      - HTTPBearer: []
      summary: Platform poses for motor centres.
      tags:
      - kinematics
  /v1/kinematics/inverse:
    post:
      description: 'Motor centres on the table for each pose (closed form, eqs. 1-6 of the paper).


        Each pose is answered on its own, as ``Robot.solve_inverse`` does: whether

        it is reachable, its motor centres and link elevations, and for an

        unreachable pose the violated constraints with the links and margins. A

        request that is malformed (or a position that cannot be in metres) is a 422.'
      operationId: inverse_kinematics
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/InverseRequest'
        required: true
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/InverseResponse'
          description: Successful Response
        '400':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Malformed request.
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Missing or invalid API token.
        '403':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: The token lacks the scope.
        '413':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Request body over the size limit.
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: 'Invalid request: errors[] point at the offending fields.'
      security:
      - HTTPBearer: []
      summary: Motor centres for platform poses, pose by pose.
      tags:
      - kinematics
  /v1/plans:
    get:
      description: A page of plans, newest first.
      operationId: list_plans
      parameters:
      - description: Only plans in this state.
        in: query
        name: status
        required: false
        schema:
          anyOf:
          - $ref: '#/components/schemas/PlanStatus'
          - type: 'null'
          description: Only plans in this state.
          title: Status
      - description: Only this method.
        in: query
        name: method
        required: false
        schema:
          anyOf:
          - enum:
            - path
            - optimal
            type: string
          - type: 'null'
          description: Only this method.
          title: Method
      - description: 'Only plans whose name is exactly this: case-sensitive, whole name, no wildcards
          or prefixes.'
        in: query
        name: name
        required: false
        schema:
          anyOf:
          - maxLength: 200
            type: string
          - type: 'null'
          description: 'Only plans whose name is exactly this: case-sensitive, whole name, no wildcards
            or prefixes.'
          title: Name
      - description: Page size.
        in: query
        name: limit
        required: false
        schema:
          default: 50
          description: Page size.
          maximum: 200
          minimum: 1
          title: Limit
          type: integer
      - description: Plans to skip.
        in: query
        name: offset
        required: false
        schema:
          default: 0
          description: Plans to skip.
          maximum: 1000000000
          minimum: 0
          title: Offset
          type: integer
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/PlanList'
          description: Successful Response
        '400':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Malformed request.
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Missing or invalid API token.
        '403':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: The token lacks the scope.
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: 'Invalid request: errors[] point at the offending fields.'
      security:
      - HTTPBearer: []
      summary: Plans, newest first, with filters and paging.
      tags:
      - plans
    post:
      description: 'Queue a plan from the first waypoint (start) to the last (goal); 202 with the plan.


        The waypoints are checked against the work volume at once (422 naming the

        pose, link and constraint); the planning itself runs in a worker process:

        poll ``GET /v1/plans/{plan_id}`` until ``status`` is ``done`` or ``failed``

        (then ``error`` holds the planner''s explanation). A full queue is a 429

        with ``Retry-After``.'
      operationId: create_plan
      parameters:
      - description: Send the same key with a retry to get the same plan back.
        in: header
        name: idempotency-key
        required: false
        schema:
          anyOf:
          - maxLength: 200
            minLength: 1
            type: string
          - type: 'null'
          description: Send the same key with a retry to get the same plan back.
          title: Idempotency-Key
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/PlanCreate'
        required: true
      responses:
        '202':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/PlanResource'
          description: Queued; Location names the plan.
        '400':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Malformed request.
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Missing or invalid API token.
        '403':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: The token lacks the scope.
        '409':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: The resource is not in a state that allows this.
        '413':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Request body over the size limit.
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: 'Invalid request: errors[] point at the offending fields.'
        '429':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: The planning queue is full; retry after Retry-After seconds.
      security:
      - HTTPBearer: []
      summary: Queue a plan through poses.
      tags:
      - plans
  /v1/plans/validate:
    post:
      description: 'Re-check a plan (the JSON form of ``Plan.to_dict``) against the service''s robot.


        The plan is judged in continuous time against the robot this service

        runs, carrying ``payload`` (the one the plan was made for when omitted; a

        plan made for other parameters is invalid, its rejection naming each

        parameter and both values) and the limits (the plan''s own when omitted).

        Every stored column is compared with the motion and the robot model.

        With ``start`` and ``goal`` (and ``start_twist``, ``end_twist``: rest by

        default), the motion''s ends are compared with them too: a gap

        over 1e-5 (m, rad, m/s, rad/s) is a rejection with check ``start`` or

        ``goal``. ``valid`` is false with ``rejections`` (check, time, sample,

        detail) when it fails; a document that is not a plan is a 422. The body

        may be up to ``max_plan_upload_bytes`` (128 MiB by default); a stored plan

        is validated by id (``POST /v1/plans/{plan_id}/validate``).'
      operationId: validate_plan
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/ValidateRequest'
        required: true
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ValidateResponse'
          description: Successful Response
        '400':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Malformed request.
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Missing or invalid API token.
        '403':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: The token lacks the scope.
        '413':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Request body over the size limit.
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: 'Invalid request: errors[] point at the offending fields.'
      security:
      - HTTPBearer: []
      summary: Check an uploaded plan independently, against this service's robot.
      tags:
      - plans
  /v1/plans/{plan_id}:
    delete:
      description: Remove the plan in any state; if it is queued or running, its work stops.
      operationId: delete_plan
      parameters:
      - description: Plan id.
        in: path
        name: plan_id
        required: true
        schema:
          description: Plan id.
          maxLength: 64
          title: Plan Id
          type: string
      responses:
        '204':
          description: Successful Response
        '400':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Malformed request.
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Missing or invalid API token.
        '403':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: The token lacks the scope.
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: No such resource.
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: 'Invalid request: errors[] point at the offending fields.'
      security:
      - HTTPBearer: []
      summary: Remove a plan; a queued or running one is cancelled.
      tags:
      - plans
    get:
      description: Status; once done the duration and the validation certificate; once failed the reason.
      operationId: get_plan
      parameters:
      - description: Plan id.
        in: path
        name: plan_id
        required: true
        schema:
          description: Plan id.
          maxLength: 64
          title: Plan Id
          type: string
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/PlanResource'
          description: Successful Response
        '400':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Malformed request.
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Missing or invalid API token.
        '403':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: The token lacks the scope.
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: No such resource.
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: 'Invalid request: errors[] point at the offending fields.'
      security:
      - HTTPBearer: []
      summary: A plan's status and summary.
      tags:
      - plans
  /v1/plans/{plan_id}/request:
    get:
      description: 'The waypoints, method, limits, payload, name and time budget the plan was asked with.


        Useful above all for a failed plan: the body can be corrected and sent

        again to ``POST /v1/plans``.'
      operationId: get_plan_request
      parameters:
      - description: Plan id.
        in: path
        name: plan_id
        required: true
        schema:
          description: Plan id.
          maxLength: 64
          title: Plan Id
          type: string
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/PlanRequest'
          description: Successful Response
        '400':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Malformed request.
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Missing or invalid API token.
        '403':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: The token lacks the scope.
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: No such resource.
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: 'Invalid request: errors[] point at the offending fields.'
      security:
      - HTTPBearer: []
      summary: The request a plan was made from.
      tags:
      - plans
  /v1/plans/{plan_id}/trajectory:
    get:
      description: 'The samples, encoded by the ``Accept`` header and streamed.


        ``application/json`` (default), ``text/csv`` (floats in their shortest

        exact form), or ``application/x-npy`` and ``application/octet-stream``

        (both NumPy ``.npy`` of a structured array).


        **Rows.** Without ``rate_hz``: the stored samples, the planner''s own grid

        (1 kHz from 0, the last at the duration) with both sides of every knot of

        the motion (the times where its acceleration law changes: two rows at one

        time, the left side first). With ``rate_hz``: the one uniform grid

        ``k / rate_hz`` for ``k = 0, 1, ...`` while before the duration, then the

        duration itself (a grid time within 1e-6 of a step of the duration is

        the duration); the plan''s motion is evaluated there (a time on a knot

        takes the knot''s right side) and the motor quantities come from the

        robot model. ``knots=true`` adds both sides of every knot.


        **Size.** A response holds at most ``max_trajectory_samples`` rows and

        ``max_trajectory_bytes`` bytes, by each encoding''s bound per row (JSON

        1140, CSV 1100, NumPy 352 bytes). A request over either is a 422 naming

        ``max_rate_hz``, the highest rate this plan allows in that encoding.'
      operationId: get_trajectory
      parameters:
      - description: Plan id.
        in: path
        name: plan_id
        required: true
        schema:
          description: Plan id.
          maxLength: 64
          title: Plan Id
          type: string
      - description: Samples of the plan's motion at this rate, Hz (k / rate_hz from 0, the last exactly
          at the duration); the stored samples when omitted.
        in: query
        name: rate_hz
        required: false
        schema:
          anyOf:
          - exclusiveMinimum: 0.0
            maximum: 20000.0
            type: number
          - type: 'null'
          description: Samples of the plan's motion at this rate, Hz (k / rate_hz from 0, the last exactly
            at the duration); the stored samples when omitted.
          title: Rate Hz
      - description: 'With rate_hz: add both sides of every knot of the motion (two rows at one time,
          the left side first), where its acceleration steps.'
        in: query
        name: knots
        required: false
        schema:
          default: false
          description: 'With rate_hz: add both sides of every knot of the motion (two rows at one time,
            the left side first), where its acceleration steps.'
          title: Knots
          type: boolean
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Trajectory'
            application/octet-stream:
              schema:
                format: binary
                type: string
            application/x-npy:
              schema:
                format: binary
                type: string
            text/csv:
              schema:
                type: string
          description: The samples, by the Accept header.
        '400':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Malformed request.
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Missing or invalid API token.
        '403':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: The token lacks the scope.
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: No such resource.
        '406':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: None of the accepted media types can be produced.
        '409':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: The resource is not in a state that allows this.
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: 'Invalid request: errors[] point at the offending fields.'
      security:
      - HTTPBearer: []
      summary: A done plan's samples as JSON, CSV or NumPy, streamed.
      tags:
      - plans
  /v1/plans/{plan_id}/validate:
    post:
      description: 'Re-check a done plan, as ``POST /v1/plans/validate`` does an uploaded one.


        The body is optional: ``{"limits": {...}, "rate_hz": ...}`` (the plan''s

        own limits and 1 kHz by default), and the requested ends to compare the

        motion''s with (``start``, ``goal``, ``start_twist``, ``end_twist``), and

        the ``payload`` on the platform (the plan''s own when omitted). The plan

        is judged in continuous time against this service''s robot carrying it;

        the answer is the same as for an upload.'
      operationId: validate_stored_plan
      parameters:
      - description: Plan id.
        in: path
        name: plan_id
        required: true
        schema:
          description: Plan id.
          maxLength: 64
          title: Plan Id
          type: string
      requestBody:
        content:
          application/json:
            schema:
              anyOf:
              - $ref: '#/components/schemas/ValidateStoredRequest'
              - type: 'null'
              title: Body
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ValidateResponse'
          description: Successful Response
        '400':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Malformed request.
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Missing or invalid API token.
        '403':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: The token lacks the scope.
        '404':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: No such resource.
        '409':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: The resource is not in a state that allows this.
        '422':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: 'Invalid request: errors[] point at the offending fields.'
      security:
      - HTTPBearer: []
      summary: Check a stored plan independently, against this service's robot.
      tags:
      - plans
  /v1/robot:
    get:
      description: The robot's parameters (SI units), its home pose, and the default limits.
      operationId: get_robot
      responses:
        '200':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/RobotInfo'
          description: Successful Response
        '401':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: Missing or invalid API token.
        '403':
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Problem'
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
          description: The token lacks the scope.
      security:
      - HTTPBearer: []
      summary: Robot parameters and default limits.
      tags:
      - robot
