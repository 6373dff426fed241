/*
 * The FMI 3.0 functions a co-simulation FMU without event mode, clocks, configuration or
 * derivatives does not provide: one list, with the reason each is refused, for the native FMUs
 * (fmi3_functions.c) and the pythonfmu3 FMUs' status shim (fmu_src/fmi3_status_shim.c), so that both
 * answer every call with the same fmi3Error and message; and the Model Exchange calls, which the
 * native FMUs implement (they define FMI3_PROVIDES_MODEL_EXCHANGE) and the shim refuses.
 *
 * The includer declares `static fmi3Status not_provided(fmi3Instance instance, const char *call,
 * const char *why)` and `static fmi3Status no_such_type(fmi3Instance instance, const char *call,
 * const char *type, const fmi3ValueReference vr[], size_t nvr)` first; this header then defines
 * every function of the list over the first, and the get and set of every FMI 3.0 type the models
 * have no variable of (all but Float64 and Int32) over the second.
 */
#ifndef DIPOLE_FMI3_NOT_PROVIDED_H
#define DIPOLE_FMI3_NOT_PROVIDED_H


#define FMI3_NOT_PROVIDED(X) \
    X(fmi3GetNumberOfVariableDependencies, (fmi3Instance instance, fmi3ValueReference valueReference, size_t* nDependencies), \
      "not provided (the dependencies are in the modelDescription's ModelStructure)") \
    X(fmi3GetVariableDependencies, (fmi3Instance instance, fmi3ValueReference dependent, size_t elementIndicesOfDependent[], fmi3ValueReference independents[], size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[], size_t nDependencies), \
      "not provided (the dependencies are in the modelDescription's ModelStructure)") \
    X(fmi3EnterConfigurationMode, (fmi3Instance instance), \
      "no structural parameters to configure") \
    X(fmi3ExitConfigurationMode, (fmi3Instance instance), \
      "no structural parameters to configure") \
    X(fmi3GetIntervalDecimal, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]), \
      "no clocks") \
    X(fmi3GetIntervalFraction, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[]), \
      "no clocks") \
    X(fmi3GetShiftDecimal, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float64 shifts[]), \
      "no clocks") \
    X(fmi3GetShiftFraction, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]), \
      "no clocks") \
    X(fmi3SetIntervalDecimal, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float64 intervals[]), \
      "no clocks") \
    X(fmi3SetIntervalFraction, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]), \
      "no clocks") \
    X(fmi3SetShiftDecimal, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float64 shifts[]), \
      "no clocks") \
    X(fmi3SetShiftFraction, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]), \
      "no clocks") \
    X(fmi3EvaluateDiscreteStates, (fmi3Instance instance), \
      "model exchange only (this FMU implements co-simulation only)") \
    X(fmi3EnterStepMode, (fmi3Instance instance), \
      "step mode follows initialization directly (no event mode: hasEventMode is false)") \
    X(fmi3GetOutputDerivatives, (fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues), \
      "not provided (maxOutputDerivativeOrder is 0)") \
    X(fmi3ActivateModelPartition, (fmi3Instance instance, fmi3ValueReference clockReference, fmi3Float64 activationTime), \
      "no clocks")

/* Model Exchange and the derivatives: the pythonfmu3 FMUs' shim refuses these (the native FMUs implement
   them) */
#define FMI3_NATIVE_ONLY(X) \
    X(fmi3GetDirectionalDerivative, (fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity), \
      "not provided (providesDirectionalDerivatives is false)") \
    X(fmi3GetAdjointDerivative, (fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity), \
      "not provided (providesAdjointDerivatives is false)") \
    X(fmi3EnterEventMode, (fmi3Instance instance), \
      "no event mode (hasEventMode is false)") \
    X(fmi3UpdateDiscreteStates, (fmi3Instance instance, fmi3Boolean* discreteStatesNeedUpdate, fmi3Boolean* terminateSimulation, fmi3Boolean* nominalsOfContinuousStatesChanged, fmi3Boolean* valuesOfContinuousStatesChanged, fmi3Boolean* nextEventTimeDefined, fmi3Float64* nextEventTime), \
      "model exchange only (this FMU implements co-simulation only)") \
    X(fmi3EnterContinuousTimeMode, (fmi3Instance instance), \
      "model exchange only (this FMU implements co-simulation only)") \
    X(fmi3CompletedIntegratorStep, (fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean* enterEventMode, fmi3Boolean* terminateSimulation), \
      "model exchange only (this FMU implements co-simulation only)") \
    X(fmi3SetTime, (fmi3Instance instance, fmi3Float64 time), \
      "model exchange only (this FMU implements co-simulation only)") \
    X(fmi3SetContinuousStates, (fmi3Instance instance, const fmi3Float64 continuousStates[], size_t nContinuousStates), \
      "model exchange only (this FMU implements co-simulation only)") \
    X(fmi3GetContinuousStateDerivatives, (fmi3Instance instance, fmi3Float64 derivatives[], size_t nContinuousStates), \
      "model exchange only (this FMU implements co-simulation only)") \
    X(fmi3GetEventIndicators, (fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators), \
      "model exchange only (this FMU implements co-simulation only)") \
    X(fmi3GetContinuousStates, (fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates), \
      "model exchange only (this FMU implements co-simulation only)") \
    X(fmi3GetNominalsOfContinuousStates, (fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates), \
      "model exchange only (this FMU implements co-simulation only)") \
    X(fmi3GetNumberOfEventIndicators, (fmi3Instance instance, size_t* nEventIndicators), \
      "model exchange only (this FMU implements co-simulation only)") \
    X(fmi3GetNumberOfContinuousStates, (fmi3Instance instance, size_t* nContinuousStates), \
      "model exchange only (this FMU implements co-simulation only)")

#if defined(__GNUC__) || defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wunused-parameter"
#endif
#define DEFINE_NOT_PROVIDED(name, params, why) \
    fmi3Status name params { return not_provided(instance, #name, why); }
FMI3_NOT_PROVIDED(DEFINE_NOT_PROVIDED)
#ifndef FMI3_NATIVE
FMI3_NATIVE_ONLY(DEFINE_NOT_PROVIDED)
#endif
#undef DEFINE_NOT_PROVIDED

/* the types the models have no variable of: any value reference is refused */
#define FMI3_OTHER_TYPES(X)                                                                                    \
    X(Float32, fmi3Float32) X(Int8, fmi3Int8) X(UInt8, fmi3UInt8) X(Int16, fmi3Int16) X(UInt16, fmi3UInt16)     \
    X(UInt32, fmi3UInt32) X(Int64, fmi3Int64) X(UInt64, fmi3UInt64) X(Boolean, fmi3Boolean) X(String, fmi3String)
#define DEFINE_GET(T, C)                                                                                      \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference valueReferences[],                   \
                          size_t nValueReferences, C values[], size_t nValues) {                                \
        return no_such_type(instance, "fmi3Get" #T, #T, valueReferences, nValueReferences);                     \
    }
#define DEFINE_SET(T, C)                                                                                      \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference valueReferences[],                   \
                          size_t nValueReferences, const C values[], size_t nValues) {                          \
        return no_such_type(instance, "fmi3Set" #T, #T, valueReferences, nValueReferences);                     \
    }
FMI3_OTHER_TYPES(DEFINE_GET)
FMI3_OTHER_TYPES(DEFINE_SET)
#undef DEFINE_GET
#undef DEFINE_SET

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    return no_such_type(instance, "fmi3GetBinary", "Binary", valueReferences, nValueReferences);
}
fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    return no_such_type(instance, "fmi3SetBinary", "Binary", valueReferences, nValueReferences);
}
fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[]) {
    return no_such_type(instance, "fmi3GetClock", "Clock", valueReferences, nValueReferences);
}
fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[]) {
    return no_such_type(instance, "fmi3SetClock", "Clock", valueReferences, nValueReferences);
}
#if defined(__GNUC__) || defined(__clang__)
#pragma GCC diagnostic pop
#endif

#endif
